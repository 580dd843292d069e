/* The POSIX clock and scheduling the target and the bare loop share (posix_rt.h). */
#define _POSIX_C_SOURCE 200809L

#include "posix_rt.h"

#include <errno.h>
#include <math.h>
#include <sched.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

uint64_t posix_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

void posix_sleep_until(uint64_t deadline_ns)
{
    struct timespec ts = {(time_t)(deadline_ns / 1000000000u), (long)(deadline_ns % 1000000000u)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
    }
}

const char *posix_realtime(int priority)
{
    struct sched_param param;
    memset(&param, 0, sizeof param);
    param.sched_priority = priority;
    if (sched_setscheduler(0, SCHED_FIFO, &param) != 0) {
        return errno == EPERM ? "SCHED_FIFO needs root or CAP_SYS_NICE (run as root, or without --realtime-priority)"
                              : "the scheduler refused SCHED_FIFO at this priority (give 1..98)";
    }
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
        return "mlockall failed: raise the memlock limit (ulimit -l unlimited) or run as root";
    }
    return NULL;
}

void lateness_reset(lateness *l)
{
    memset(l, 0, sizeof *l);
}

void lateness_add(lateness *l, uint64_t late_ns)
{
    uint64_t bin = late_ns / 1000u;
    l->bins[bin < LATENESS_BINS ? bin : LATENESS_BINS - 1u]++;
    l->count++;
    if (late_ns > l->max_ns) {
        l->max_ns = late_ns;
    }
}

double lateness_percentile_us(const lateness *l, double q)
{
    if (l->count == 0) {
        return 0.0;
    }
    uint64_t rank = (uint64_t)ceil(q * (double)l->count / 100.0);
    uint64_t seen = 0;
    for (uint32_t b = 0; b < LATENESS_BINS; b++) {
        seen += l->bins[b];
        if (seen >= rank) {
            return b;
        }
    }
    return LATENESS_BINS - 1u;
}
