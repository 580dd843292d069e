/* The periods of a session: sample 0 (R1, L1), command validity (C1-C6), the real-time tick (R3-R7,
 * W1-W4), the lockstep period (L2-L4), the hard pressure limit (V1) and the guard that holds the
 * safe state and V1 outside the running periods (W5, W6). */
#include "parc_internal.h"

/* C4: within the WELCOME's range; a NaN fails both comparisons */
static bool in_range(const parc_target *t, double v)
{
    return t->cfg.min_voltage_v <= v && v <= t->cfg.max_voltage_v;
}

/* the time the HAL acts at: lockstep samples k at the simulated time base + k * P, real time now */
static uint64_t plant_time(const parc_target *t, uint32_t index, uint64_t now)
{
    if (t->mode == PARC_MODE_LOCKSTEP && (t->state == PARC_WAITING || t->state == PARC_RUNNING)) {
        return t->lockstep_base_ns + (uint64_t)index * t->period_ns;
    }
    return now;
}

static void read_sensors(parc_target *t, uint64_t t_ns)
{
    t->hal.read_sensors(t->hal.ctx, t_ns, &t->newest);
}

/* V1 and the valves: a chamber above the limit (by the newest reading) vents whatever the command;
 * the record says what the valves were held at */
static void drive(parc_target *t, uint64_t t_ns, parc_period_record *rec)
{
    double limit = t->cfg.max_pressure_pa;
    if (limit != 0.0 && t->newest.pressure_a_pa > limit) {
        rec->valve_a_v = t->cfg.vent_voltage_v;
        rec->status |= PARC_STATUS_VENTING;
    }
    if (limit != 0.0 && t->newest.pressure_b_pa > limit) {
        rec->valve_b_v = t->cfg.vent_voltage_v;
        rec->status |= PARC_STATUS_VENTING;
    }
    if (rec->status == PARC_STATUS_SAFE || rec->status == (PARC_STATUS_SAFE | PARC_STATUS_WATCHDOG)) {
        t->hal.safe_state(t->hal.ctx, t_ns, rec->valve_a_v, rec->valve_b_v);
    } else {
        t->hal.write_valves(t->hal.ctx, t_ns, rec->valve_a_v, rec->valve_b_v);
    }
}

/* the command of a period: the watchdog's safe state (W1), a safe-flagged command's (C5), or the
 * newest valid command (R3) */
static parc_period_record command_record(const parc_target *t, bool watchdog)
{
    parc_period_record rec = {-1, t->safe_a_v, t->safe_b_v, PARC_STATUS_SAFE};
    if (watchdog) {
        rec.status |= PARC_STATUS_WATCHDOG;
    } else if ((t->command.flags & PARC_COMMAND_SAFE) == 0) {
        rec.applied_index = (int32_t)t->command.answers;
        rec.valve_a_v = t->command.valve_a_v;
        rec.valve_b_v = t->command.valve_b_v;
        rec.status = 0;
    }
    return rec;
}

static void start_period(parc_target *t, uint64_t t_ns, bool watchdog)
{
    parc_period_record rec = command_record(t, watchdog);
    drive(t, t_ns, &rec);
    t->stats.safe_state_periods += (rec.status & PARC_STATUS_SAFE) ? 1u : 0u;
    t->report.venting_periods += (rec.status & PARC_STATUS_VENTING) ? 1u : 0u;
    t->period = rec;
}

/* a new sample, first sending: it reports the period that just ended (R7) */
static void send_new_sample(parc_target *t, uint32_t index, uint64_t target_time_ns, uint32_t status,
                            const parc_period_record *ended, uint64_t now)
{
    parc_sample s;
    s.index = index;
    s.target_time_ns = target_time_ns;
    s.pressure_a_pa = t->newest.pressure_a_pa;
    s.pressure_b_pa = t->newest.pressure_b_pa;
    s.supply_pressure_pa = t->newest.supply_pressure_pa;
    s.position_m = t->newest.position_m;
    s.velocity_m_per_s = t->newest.velocity_m_per_s;
    s.status = status | ended->status | (t->newest.fault ? PARC_STATUS_SENSOR_FAULT : 0u);
    s.applied_index = ended->applied_index;
    s.applied_valve_a_v = ended->valve_a_v;
    s.applied_valve_b_v = ended->valve_b_v;
    t->waiting = s;
    t->waiting_sent_ns = now;
    t->fresh = false;
    parc_note_sent(t, index, now);
    parc_msg m = {0};
    m.type = PARC_SAMPLE;
    m.session = t->session;
    m.u.sample = s;
    parc_send(t, &t->peer, &m);
}

/* R1, L1: on START, sample 0 with time 0, no period before it, the safe voltages */
void parc_send_sample_0(parc_target *t)
{
    uint64_t now = t->hal.now_ns(t->hal.ctx);
    t->lockstep_base_ns = now;
    t->state = PARC_WAITING;
    read_sensors(t, plant_time(t, 0, now));
    parc_period_record none = {-1, t->safe_a_v, t->safe_b_v, 0};
    send_new_sample(t, 0, 0, 0, &none, now);
}

void parc_resend_waiting(parc_target *t, uint64_t now)
{
    parc_msg m = {0};
    m.type = PARC_SAMPLE;
    m.session = t->session;
    m.u.sample = t->waiting;
    t->waiting_sent_ns = now;
    parc_send(t, &t->peer, &m);
}

/* L2, L4: period k computed with the command answering sample k, sample k + 1 sent at once */
static void lockstep_period(parc_target *t, uint64_t now)
{
    uint32_t k = t->waiting.index;
    start_period(t, plant_time(t, k, now), false);
    if (t->cfg.periods != 0 && k + 1u >= t->cfg.periods) {
        t->stats.periods = t->cfg.periods;
        parc_end_session(t, PARC_BYE_FINISHED);
        return;
    }
    read_sensors(t, plant_time(t, k + 1u, now));
    t->stats.periods = k + 1u;
    send_new_sample(t, k + 1u, (uint64_t)(k + 1u) * t->period_ns, 0, &t->period, now);
}

/* C1-C4; a valid command answering sample 0 is the epoch (R2) */
void parc_accept_command(parc_target *t, const parc_command *c, uint64_t now)
{
    bool answered_sent = t->state != PARC_OPEN && c->answers <= t->waiting.index;    /* C2 */
    bool newer = !t->has_command || c->answers > t->command.answers;                  /* C3 */
    if (!answered_sent || !newer || !in_range(t, c->valve_a_v) || !in_range(t, c->valve_b_v)) {
        t->stats.stale_commands++;
        return;
    }
    uint64_t sent_ns;
    if (parc_sent_at(t, c->answers, &sent_ns)) {
        parc_count_latency(t, now - sent_ns);   /* N9 */
    }
    t->stats.commands_applied++;
    t->command = *c;
    t->has_command = true;
    t->command_at_ns = now;
    t->fresh = true;
    if (t->state == PARC_WAITING) {
        t->state = PARC_RUNNING;
        t->t0_ns = now;
        t->report.started_ns = now;
        if (t->mode == PARC_MODE_REALTIME) {
            start_period(t, now, false);   /* period 0 takes the command at T0 */
            t->next_tick = 1;
            return;
        }
    }
    if (t->mode == PARC_MODE_LOCKSTEP) {
        lockstep_period(t, now);
    }
}

/* R4: periods whose tick never came (N3, N8); the valves held the command of the period before over
 * them, and they count as its periods (N4) */
static void skip_periods(parc_target *t, uint32_t skipped)
{
    t->stats.overruns += skipped;
    t->stats.missed_periods += skipped;
    t->stats.safe_state_periods += (t->period.status & PARC_STATUS_SAFE) ? skipped : 0u;
    t->report.venting_periods += (t->period.status & PARC_STATUS_VENTING) ? skipped : 0u;
}

/* R3-R6, W1-W2, N3, N8: the tick due at T0 + j * P, taken at now (a late tick is tick m) */
void parc_realtime_tick(parc_target *t, uint64_t now)
{
    uint32_t j = t->next_tick;
    uint64_t m = (now - t->t0_ns) / t->period_ns;
    uint32_t n = t->cfg.periods;
    if (n != 0 && m >= n) {   /* tick N ends the session; the ticks before it that never came are overruns */
        skip_periods(t, n - j);
        t->stats.periods = n;
        t->report.ticks++;
        parc_end_session(t, PARC_BYE_FINISHED);
        return;
    }
    uint32_t status = 0;
    if (m > j) {
        skip_periods(t, (uint32_t)m - j);
        status = PARC_STATUS_OVERRUN;
        j = (uint32_t)m;
    }
    t->report.ticks++;
    t->stats.periods = j;
    bool watchdog = now - t->command_at_ns >= t->watchdog_ns;
    if (watchdog && !t->watchdog_held) {
        parc_count_trip(t, j, now - t->command_at_ns, now);
    }
    t->watchdog_held = watchdog;
    t->stats.missed_periods += t->fresh ? 0u : 1u;
    read_sensors(t, now);
    parc_period_record ended = t->period;
    start_period(t, now, watchdog);
    send_new_sample(t, j, now - t->t0_ns, status, &ended, now);
    t->next_tick = j + 1u;
}

/* outside the running periods the valves hold the safe state (W5, W6), and V1 holds */
void parc_guard(parc_target *t, uint64_t now)
{
    bool session = t->state == PARC_OPEN || t->state == PARC_WAITING || t->state == PARC_ENDING;
    uint64_t t_ns = plant_time(t, t->state == PARC_WAITING ? 0u : t->waiting.index, now);
    read_sensors(t, t_ns);
    parc_period_record rec = {-1, session ? t->safe_a_v : t->idle_voltage_a_v,
                              session ? t->safe_b_v : t->idle_voltage_b_v, PARC_STATUS_SAFE};
    drive(t, t_ns, &rec);
}
