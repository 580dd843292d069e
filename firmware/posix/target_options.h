/* parc-target's command line: what it serves and how, checked before anything starts. */
#ifndef TARGET_OPTIONS_H
#define TARGET_OPTIONS_H

#include <stdint.h>

#include "parc_target.h"

typedef struct {
    uint32_t listen_host;     /* IPv4, host byte order */
    uint16_t listen_port;     /* 0: any free port */
    const char *listen_text;
    parc_target_config cfg;
    uint32_t sessions;        /* sessions to serve before exiting; 0: until a signal */
    int realtime_priority;    /* 0: the default scheduler */
    const char *stats_path;   /* NULL: none */
} target_options;

/* parses argv into *o; on an error prints one sentence and exits 2; --help prints and exits 0 */
void target_options_parse(int argc, char **argv, target_options *o);

#endif
