/* The statistics of a session (N1-N9): the latency histogram and its nearest-rank percentiles, the
 * first-send times of the newest samples, the watchdog trips, and STATS frozen at the end (X3). */
#include <string.h>

#include "parc_internal.h"

void parc_count_reset(parc_target *t)
{
    memset(&t->stats, 0, sizeof t->stats);
    memset(t->latency_bins, 0, sizeof t->latency_bins);
    memset(t->sent_index, 0xFF, sizeof t->sent_index);
    memset(&t->report, 0, sizeof t->report);
    t->latencies = 0;
}

/* N9: bin b holds the latencies in ((b - 1) * 10 us, b * 10 us]; the bin's upper edge is reported */
void parc_count_latency(parc_target *t, uint64_t latency_ns)
{
    uint64_t bin = (latency_ns + PARC_LATENCY_BIN_NS - 1u) / PARC_LATENCY_BIN_NS;
    if (bin == 0) {
        bin = 1;
    }
    if (bin >= PARC_LATENCY_BINS) {
        bin = PARC_LATENCY_BINS - 1u;
    }
    t->latency_bins[bin]++;
    t->latencies++;
}

/* the value at rank ceil(q * n / 100) of the n latencies sorted, in us; 0 when n = 0 */
static uint32_t latency_percentile_us(const parc_target *t, uint32_t q)
{
    if (t->latencies == 0) {
        return 0;
    }
    uint64_t rank = ((uint64_t)q * t->latencies + 99u) / 100u;
    uint64_t seen = 0;
    for (uint32_t b = 0; b < PARC_LATENCY_BINS; b++) {
        seen += t->latency_bins[b];
        if (seen >= rank) {
            return b * (PARC_LATENCY_BIN_NS / 1000u);
        }
    }
    return (PARC_LATENCY_BINS - 1u) * (PARC_LATENCY_BIN_NS / 1000u);
}

void parc_count_trip(parc_target *t, uint32_t period, uint64_t reaction_ns, uint64_t at_ns)
{
    parc_report *r = &t->report;
    if (r->trips_logged == PARC_TRIP_LOG) {   /* keep the newest: drop the oldest */
        memmove(&r->trips[0], &r->trips[1], (PARC_TRIP_LOG - 1u) * sizeof r->trips[0]);
        r->trips_logged--;
    }
    parc_trip trip = {period, reaction_ns, at_ns};
    r->trips[r->trips_logged++] = trip;
    if (reaction_ns > r->watchdog_reaction_max_ns) {
        r->watchdog_reaction_max_ns = reaction_ns;
    }
    t->stats.watchdog_trips++;
}

void parc_note_sent(parc_target *t, uint32_t index, uint64_t at_ns)
{
    t->sent_index[index % PARC_SENT_RING] = index;
    t->sent_at_ns[index % PARC_SENT_RING] = at_ns;
}

bool parc_sent_at(const parc_target *t, uint32_t index, uint64_t *at_ns)
{
    if (t->sent_index[index % PARC_SENT_RING] != index) {
        return false;
    }
    *at_ns = t->sent_at_ns[index % PARC_SENT_RING];
    return true;
}

/* X3: the STATS every copy carries, the session counted from its first WELCOME to now */
void parc_freeze_stats(parc_target *t)
{
    t->stats.latency_p50_us = latency_percentile_us(t, 50);
    t->stats.latency_p99_us = latency_percentile_us(t, 99);
    memset(&t->end_stats, 0, sizeof t->end_stats);
    t->end_stats.type = PARC_STATS;
    t->end_stats.session = t->session;
    t->end_stats.u.stats = t->stats;
    t->report.stats = t->stats;
}
