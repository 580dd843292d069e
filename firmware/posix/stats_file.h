/* A closed session's statistics as one JSON object: STATS's fields, the target's own account (the
 * watchdog's trips, venting) and the lateness of its ticks. */
#ifndef STATS_FILE_H
#define STATS_FILE_H

#include <stdio.h>

#include "parc_target.h"
#include "posix_rt.h"

typedef struct {
    const char *identity;
    int realtime_priority;
    uint32_t bad_outside_session;
} stats_context;

void stats_write(FILE *out, const parc_report *r, const lateness *ticks, const stats_context *c);

/* written to path.tmp, then renamed over path; 0 on success */
int stats_save(const char *path, const parc_report *r, const lateness *ticks, const stats_context *c);

/* whether path can be written (its folder exists and takes a file); checked before serving */
int stats_path_writable(const char *path);

#endif
