/* The statistics file (stats_file.h). */
#define _POSIX_C_SOURCE 200809L

#include "stats_file.h"

#include <string.h>

static const char *end_name(uint8_t reason)
{
    return reason == PARC_BYE_FINISHED ? "finished" : (reason == PARC_BYE_STOPPED ? "stopped" : "error");
}

static void write_trips(FILE *out, const parc_report *r)
{
    fprintf(out, "  \"watchdog_trip_at\": [");
    for (uint32_t i = 0; i < r->trips_logged; i++) {
        const parc_trip *trip = &r->trips[i];
        fprintf(out, "%s{\"period\": %u, \"reaction_ms\": %.3f, \"at_monotonic_ns\": %llu}", i ? ", " : "",
                (unsigned)trip->period, (double)trip->reaction_ns / 1e6, (unsigned long long)trip->at_ns);
    }
    fprintf(out, "],\n");
}

void stats_write(FILE *out, const parc_report *r, const lateness *ticks, const stats_context *c)
{
    const parc_stats *s = &r->stats;
    fprintf(out, "{\n  \"identity\": \"%s\",\n  \"mode\": \"%s\",\n  \"session\": %u,\n", c->identity,
            r->mode == PARC_MODE_LOCKSTEP ? "lockstep" : "realtime", (unsigned)r->session);
    fprintf(out, "  \"period_ns\": %u,\n  \"watchdog_ms\": %u,\n", (unsigned)r->period_ns, (unsigned)r->watchdog_ms);
    fprintf(out, "  \"periods\": %u,\n  \"commands_applied\": %u,\n  \"missed_periods\": %u,\n", (unsigned)s->periods,
            (unsigned)s->commands_applied, (unsigned)s->missed_periods);
    fprintf(out, "  \"safe_state_periods\": %u,\n  \"watchdog_trips\": %u,\n", (unsigned)s->safe_state_periods,
            (unsigned)s->watchdog_trips);
    if (s->watchdog_trips > 0) {
        fprintf(out, "  \"watchdog_reaction_ms_max\": %.3f,\n", (double)r->watchdog_reaction_max_ns / 1e6);
    } else {
        fprintf(out, "  \"watchdog_reaction_ms_max\": null,\n");
    }
    write_trips(out, r);
    fprintf(out, "  \"bad_datagrams\": %u,\n  \"bad_datagrams_outside_session\": %u,\n", (unsigned)s->bad_datagrams,
            (unsigned)c->bad_outside_session);
    fprintf(out, "  \"stale_commands\": %u,\n  \"overruns\": %u,\n  \"venting_periods\": %u,\n",
            (unsigned)s->stale_commands, (unsigned)s->overruns, (unsigned)r->venting_periods);
    fprintf(out, "  \"end\": \"%s\",\n", end_name(r->end_reason));
    fprintf(out, "  \"latency_p50_us\": %u,\n  \"latency_p99_us\": %u,\n", (unsigned)s->latency_p50_us,
            (unsigned)s->latency_p99_us);
    fprintf(out, "  \"latency_p50_ms\": %.3f,\n  \"latency_p99_ms\": %.3f,\n", s->latency_p50_us / 1000.0,
            s->latency_p99_us / 1000.0);
    fprintf(out, "  \"ticks\": %llu,\n  \"lateness_p50_us\": %.0f,\n  \"lateness_p99_us\": %.0f,\n",
            (unsigned long long)ticks->count, lateness_percentile_us(ticks, 50.0),
            lateness_percentile_us(ticks, 99.0));
    fprintf(out, "  \"lateness_max_us\": %.1f,\n  \"realtime_priority\": %d,\n", (double)ticks->max_ns / 1000.0,
            c->realtime_priority);
    fprintf(out, "  \"started_monotonic_ns\": %llu,\n  \"ended_monotonic_ns\": %llu\n}\n",
            (unsigned long long)r->started_ns, (unsigned long long)r->ended_ns);
}

#define PATH_CAPACITY 4096

/* path.tmp into buf; 0 when it does not fit */
static int temporary_name(const char *path, char *buf)
{
    size_t n = strlen(path);
    if (n + 5 > PATH_CAPACITY) {
        return 0;
    }
    memcpy(buf, path, n);
    memcpy(buf + n, ".tmp", 5);
    return 1;
}

int stats_save(const char *path, const parc_report *r, const lateness *ticks, const stats_context *c)
{
    char tmp[PATH_CAPACITY];
    if (!temporary_name(path, tmp)) {
        return -1;
    }
    FILE *out = fopen(tmp, "w");
    if (out == NULL) {
        return -1;
    }
    stats_write(out, r, ticks, c);
    return fclose(out) == 0 && rename(tmp, path) == 0 ? 0 : -1;
}

int stats_path_writable(const char *path)
{
    char tmp[PATH_CAPACITY];
    if (!temporary_name(path, tmp)) {
        return 0;
    }
    FILE *out = fopen(tmp, "w");
    if (out == NULL) {
        return 0;
    }
    fclose(out);
    remove(tmp);
    return 1;
}
