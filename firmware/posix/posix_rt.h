/* What the POSIX target and the bare loop share: the monotonic clock, absolute sleeps, SCHED_FIFO with
 * locked memory, and the lateness of wake-ups against their deadlines (p50, p99, max). */
#ifndef POSIX_RT_H
#define POSIX_RT_H

#include <stdint.h>

/* CLOCK_MONOTONIC [ns] */
uint64_t posix_now_ns(void);

/* clock_nanosleep to an absolute CLOCK_MONOTONIC deadline (resumed when a signal interrupts it) */
void posix_sleep_until(uint64_t deadline_ns);

/* SCHED_FIFO at priority (1..98) and mlockall(MCL_CURRENT | MCL_FUTURE); NULL when both took, else
 * one sentence saying what failed and what to do */
const char *posix_realtime(int priority);

/* lateness in 1 us bins up to 20 ms (later wake-ups count in the last bin); the max exactly */
#define LATENESS_BINS 20001u
typedef struct {
    uint32_t bins[LATENESS_BINS];
    uint64_t count;
    uint64_t max_ns;
} lateness;

void lateness_reset(lateness *l);
void lateness_add(lateness *l, uint64_t late_ns);
/* the nearest-rank percentile q (0 < q <= 100) [us]; 0 when empty */
double lateness_percentile_us(const lateness *l, double q);

#endif
