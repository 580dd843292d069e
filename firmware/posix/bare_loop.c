/* bare-loop: the measuring stick for the target's own lateness. It sleeps with clock_nanosleep to
 * absolute CLOCK_MONOTONIC deadlines every period and does nothing else; what it measures (wake-up
 * minus deadline, p50, p99, max) is what the machine gives a loop at that priority, which the
 * target's own figure is compared with. */
#define _POSIX_C_SOURCE 200809L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "posix_rt.h"

static lateness measured;

static void usage(FILE *out)
{
    fprintf(out,
            "usage: bare-loop [--seconds S] [--period-ns NS] [--realtime-priority P] [--json]\n"
            "  --seconds S             how long to measure (default 10)\n"
            "  --period-ns NS          the period of the deadlines (default 1000000: 1 kHz)\n"
            "  --realtime-priority P   SCHED_FIFO priority 1..98 with memory locked (needs root); 0: off\n"
            "  --json                  print the figures as one JSON object\n");
}

static long number(const char *option, const char *text, long lowest, long highest)
{
    char *end = NULL;
    long v = strtol(text, &end, 10);
    if (end == text || *end != '\0' || v < lowest || v > highest) {
        fprintf(stderr, "bare-loop: %s takes an integer within %ld..%ld (got '%s').\n", option, lowest, highest,
                text);
        exit(2);
    }
    return v;
}

int main(int argc, char **argv)
{
    long seconds = 10, period_ns = 1000000, priority = 0;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        const char *next = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(argv[i], "--json") == 0) {
            json = 1;
        } else if (next != NULL && strcmp(argv[i], "--seconds") == 0) {
            seconds = number("--seconds", next, 1, 86400);
            i++;
        } else if (next != NULL && strcmp(argv[i], "--period-ns") == 0) {
            period_ns = number("--period-ns", next, 10000, 1000000000);
            i++;
        } else if (next != NULL && strcmp(argv[i], "--realtime-priority") == 0) {
            priority = number("--realtime-priority", next, 0, 98);
            i++;
        } else {
            fprintf(stderr, "bare-loop: unknown option or missing value '%s'; see bare-loop --help.\n", argv[i]);
            return 2;
        }
    }
    if (priority > 0) {
        const char *why = posix_realtime((int)priority);
        if (why != NULL) {
            fprintf(stderr, "bare-loop: %s.\n", why);
            return 2;
        }
    }
    lateness_reset(&measured);
    uint64_t wakeups = (uint64_t)seconds * 1000000000u / (uint64_t)period_ns;
    uint64_t deadline = posix_now_ns() + (uint64_t)period_ns;
    for (uint64_t k = 0; k < wakeups; k++) {
        posix_sleep_until(deadline);
        uint64_t now = posix_now_ns();
        lateness_add(&measured, now - deadline);
        deadline += (uint64_t)period_ns;
        while (deadline <= now) {   /* a wake-up later than a period: the deadlines it slept through */
            deadline += (uint64_t)period_ns;
        }
    }
    double p50 = lateness_percentile_us(&measured, 50.0), p99 = lateness_percentile_us(&measured, 99.0);
    double max_us = (double)measured.max_ns / 1000.0;
    if (json) {
        printf("{\"wakeups\": %llu, \"period_ns\": %ld, \"realtime_priority\": %ld, \"lateness_p50_us\": %.0f, "
               "\"lateness_p99_us\": %.0f, \"lateness_max_us\": %.1f}\n",
               (unsigned long long)measured.count, period_ns, priority, p50, p99, max_us);
    } else {
        printf("bare-loop: %llu wake-ups every %ld ns at %s: lateness p50 %.0f us, p99 %.0f us, max %.1f us\n",
               (unsigned long long)measured.count, period_ns, priority > 0 ? "SCHED_FIFO" : "SCHED_OTHER", p50, p99,
               max_us);
    }
    return 0;
}
