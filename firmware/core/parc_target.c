/* The target's session machine: what a received datagram does in each state (the table of
 * docs/reference/rig_sessions.md), the handshake (H2, H3, H6, H7), sessions (S1-S7), the end of a
 * session (X1-X4) and the timed work of each state. */
#include <string.h>

#include "parc_internal.h"

/* --- sending ---------------------------------------------------------------------------------- */

void parc_send(parc_target *t, const parc_addr *to, parc_msg *msg)
{
    uint8_t buf[PARC_MAX_SIZE];
    msg->sequence = t->tx_sequence++;   /* E7: every datagram sent, re-sends and copies included */
    size_t n = parc_encode(msg, buf, sizeof buf);
    if (n != 0) {
        t->link.send(t->link.ctx, to, buf, (uint32_t)n);
    }
}

/* REFUSE's sentence, built without a formatter: text and unsigned numbers */
typedef struct {
    char s[PARC_TEXT_SIZE + 1];
    size_t n;
} sentence;

static void say(sentence *b, const char *text)
{
    while (*text != '\0' && b->n < PARC_TEXT_SIZE) {
        b->s[b->n++] = *text++;
    }
    b->s[b->n] = '\0';
}

static void say_u32(sentence *b, uint32_t v)
{
    char digits[11];
    int n = 0;
    do {
        digits[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0);
    char text[11];
    for (int i = 0; i < n; i++) {
        text[i] = digits[n - 1 - i];
    }
    text[n] = '\0';
    say(b, text);
}

/* a voltage of the configured range, in volts with two decimals (0 <= v <= 10, checked at init) */
static void say_volts(sentence *b, double v)
{
    uint32_t cv = (uint32_t)(v * 100.0 + 0.5);
    say_u32(b, cv / 100u);
    say(b, ".");
    say(b, cv % 100u < 10u ? "0" : "");
    say_u32(b, cv % 100u);
}

static void refuse(parc_target *t, const parc_addr *to, uint32_t session, uint8_t reason)
{
    sentence b = {{0}, 0};
    switch (reason) {
    case PARC_REFUSE_VERSION:
        say(&b, "this target speaks version ");
        say_u32(&b, PARC_VERSION);
        break;
    case PARC_REFUSE_PERIOD:
        say(&b, "this target samples every ");
        say_u32(&b, t->cfg.period_ns);
        say(&b, " ns");
        break;
    case PARC_REFUSE_MODE:
        say(&b, (t->cfg.modes & PARC_SERVES_REALTIME) ? "this target runs real time only"
                                                      : "this target runs lockstep only");
        break;
    case PARC_REFUSE_BUSY:
        say(&b, "this target is busy with another session");
        break;
    case PARC_REFUSE_NO_SESSION:
        say(&b, "this target has no such session: send HELLO for a new one");
        break;
    case PARC_REFUSE_WATCHDOG:
        say(&b, "the watchdog must be 1..");
        say_u32(&b, t->cfg.watchdog_limit_ms);
        say(&b, " ms and at least one period");
        break;
    default:
        say(&b, "safe voltages must lie within ");
        say_volts(&b, t->cfg.min_voltage_v);
        say(&b, "..");
        say_volts(&b, t->cfg.max_voltage_v);
        say(&b, " V");
        break;
    }
    parc_msg m = {0};
    m.type = PARC_REFUSE;
    m.session = session;
    m.u.refuse.reason = reason;
    m.u.refuse.target_version = PARC_VERSION;
    parc_set_text(m.u.refuse.text, PARC_TEXT_SIZE, b.s);
    parc_send(t, to, &m);
}

static void welcome(parc_target *t)
{
    parc_msg m = {0};
    m.type = PARC_WELCOME;
    m.session = t->session;
    m.u.welcome.period_ns = (uint32_t)t->period_ns;                 /* H3: the HELLO's */
    m.u.welcome.watchdog_ms = (uint32_t)(t->watchdog_ns / 1000000u);
    m.u.welcome.periods = t->cfg.periods;
    m.u.welcome.min_voltage_v = t->cfg.min_voltage_v;
    m.u.welcome.max_voltage_v = t->cfg.max_voltage_v;
    m.u.welcome.max_pressure_pa = t->cfg.max_pressure_pa;
    parc_set_text(m.u.welcome.identity, PARC_IDENTITY_SIZE, t->cfg.identity);
    parc_send(t, &t->peer, &m);
}

/* --- configuration and power-up ---------------------------------------------------------------- */

static bool volts_ok(double v)
{
    return v >= 0.0 && v <= 10.0;   /* false for a NaN */
}

static size_t text_length(const char *text)
{
    size_t n = 0;
    while (text[n] != '\0' && n <= PARC_IDENTITY_SIZE) {
        n++;
    }
    return n;
}

const char *parc_target_config_error(const parc_target_config *c)
{
    if (c->period_ns == 0) {
        return "period_ns";
    }
    if ((c->modes & (PARC_SERVES_REALTIME | PARC_SERVES_LOCKSTEP)) == 0 || c->modes > 3u) {
        return "modes";
    }
    if (c->watchdog_limit_ms == 0 || (uint64_t)c->watchdog_limit_ms * 1000000u < c->period_ns) {
        return "watchdog_limit_ms";
    }
    if (!volts_ok(c->min_voltage_v) || !volts_ok(c->max_voltage_v) || !(c->min_voltage_v < c->max_voltage_v)) {
        return "min_voltage_v";
    }
    if (!(c->max_pressure_pa >= 0.0) || c->max_pressure_pa > 1e9) {
        return "max_pressure_pa";
    }
    if (!volts_ok(c->vent_voltage_v)) {
        return "vent_voltage_v";
    }
    if (!volts_ok(c->power_up_voltage_a_v) || !volts_ok(c->power_up_voltage_b_v)) {
        return "power_up_voltage_a_v";
    }
    if (c->session_timeout_ns < PARC_MIN_SESSION_TIMEOUT_NS) {
        return "session_timeout_ns";
    }
    if (c->identity == NULL || text_length(c->identity) > PARC_IDENTITY_SIZE) {
        return "identity";
    }
    return NULL;
}

void parc_target_init(parc_target *t, const parc_target_config *cfg, const parc_hal *hal, const parc_link *link)
{
    memset(t, 0, sizeof *t);
    t->cfg = *cfg;
    t->hal = *hal;
    t->link = *link;
    t->state = PARC_IDLE;
    t->idle_voltage_a_v = cfg->power_up_voltage_a_v;   /* W6 */
    t->idle_voltage_b_v = cfg->power_up_voltage_b_v;
    uint64_t now = hal->now_ns(hal->ctx);
    hal->safe_state(hal->ctx, now, t->idle_voltage_a_v, t->idle_voltage_b_v);
    t->next_guard_ns = now;
    parc_count_reset(t);
}

/* --- opening and ending ---------------------------------------------------------------------- */

static bool voltage_in_range(const parc_target *t, double v)
{
    return t->cfg.min_voltage_v <= v && v <= t->cfg.max_voltage_v;
}

/* H2: mode, period, watchdog, safe voltages, in this order; then OPEN and WELCOME */
static void open_session(parc_target *t, const parc_msg *m, const parc_addr *from, uint64_t now)
{
    const parc_hello *h = &m->u.hello;
    uint8_t serves = h->mode == PARC_MODE_REALTIME ? PARC_SERVES_REALTIME : PARC_SERVES_LOCKSTEP;
    uint8_t reason = 0;
    if ((t->cfg.modes & serves) == 0) {
        reason = PARC_REFUSE_MODE;
    } else if (h->period_ns != t->cfg.period_ns) {
        reason = PARC_REFUSE_PERIOD;
    } else if (h->watchdog_ms < 1u || (uint64_t)h->watchdog_ms * 1000000u < h->period_ns ||
               h->watchdog_ms > t->cfg.watchdog_limit_ms) {
        reason = PARC_REFUSE_WATCHDOG;
    } else if (!voltage_in_range(t, h->safe_voltage_a_v) || !voltage_in_range(t, h->safe_voltage_b_v)) {
        reason = PARC_REFUSE_SAFE_VOLTAGE;
    }
    if (reason != 0) {
        refuse(t, from, m->session, reason);
        return;
    }
    parc_count_reset(t);
    t->session = m->session;
    t->peer = *from;
    t->mode = h->mode;
    t->period_ns = h->period_ns;
    t->watchdog_ns = (uint64_t)h->watchdog_ms * 1000000u;
    t->safe_a_v = h->safe_voltage_a_v;
    t->safe_b_v = h->safe_voltage_b_v;
    t->last_heard_ns = now;
    t->has_command = false;
    t->fresh = false;
    t->watchdog_held = false;
    t->next_tick = 0;
    t->waiting.index = 0;
    t->state = PARC_OPEN;
    t->report.session = t->session;
    t->report.mode = t->mode;
    t->report.period_ns = h->period_ns;
    t->report.watchdog_ms = h->watchdog_ms;
    t->hal.safe_state(t->hal.ctx, now, t->safe_a_v, t->safe_b_v);   /* W5 */
    welcome(t);
}

static void send_end_copy(parc_target *t)
{
    parc_send(t, &t->peer, &t->end_stats);
    parc_send(t, &t->peer, &t->end_bye);
    t->copies_sent++;
}

/* X1-X4: the safe state at once, STATS and BYE three times, then the last closed session */
void parc_end_session(parc_target *t, uint8_t reason)
{
    uint64_t now = t->hal.now_ns(t->hal.ctx);
    t->hal.safe_state(t->hal.ctx, now, t->safe_a_v, t->safe_b_v);   /* X2 */
    t->idle_voltage_a_v = t->safe_a_v;                                /* W6 */
    t->idle_voltage_b_v = t->safe_b_v;
    parc_freeze_stats(t);
    memset(&t->end_bye, 0, sizeof t->end_bye);
    t->end_bye.type = PARC_BYE;
    t->end_bye.session = t->session;
    t->end_bye.u.bye.reason = reason;
    t->report.end_reason = reason;
    t->report.ended_ns = now;
    t->last_closed = t->session;                                      /* S3 */
    t->state = PARC_ENDING;
    t->ended_ns = now;
    t->copies_sent = 0;
    t->next_guard_ns = now + t->period_ns;
    send_end_copy(t);
}

void parc_target_fault(parc_target *t)
{
    if (t->state == PARC_OPEN || t->state == PARC_WAITING || t->state == PARC_RUNNING) {
        parc_end_session(t, PARC_BYE_ERROR);
    }
}

/* --- receiving ------------------------------------------------------------------------------- */

static bool in_session(const parc_target *t)
{
    return t->state == PARC_OPEN || t->state == PARC_WAITING || t->state == PARC_RUNNING;
}

/* a well-formed datagram of the open session (its number and its HELLO's address) */
static void of_open_session(parc_target *t, const parc_msg *m, uint64_t now)
{
    t->last_heard_ns = now;   /* S6: every well-formed datagram of the session counts */
    switch (m->type) {
    case PARC_HELLO:
        welcome(t);           /* H6 */
        break;
    case PARC_START:
        if (t->state == PARC_OPEN) {
            parc_send_sample_0(t);   /* S7: ignored in WAITING and RUNNING */
        }
        break;
    case PARC_COMMAND:
        parc_accept_command(t, &m->u.command, now);
        break;
    default:   /* BYE: S5 */
        parc_end_session(t, PARC_BYE_STOPPED);
        break;
    }
}

/* a well-formed datagram of any other session (S2-S4) */
static void of_other_session(parc_target *t, const parc_msg *m, const parc_addr *from, uint64_t now)
{
    if (m->session == t->last_closed) {
        return;   /* S3: dropped, not counted */
    }
    switch (m->type) {
    case PARC_HELLO:
        if (t->state == PARC_IDLE) {
            open_session(t, m, from, now);
        } else if (in_session(t)) {
            refuse(t, from, m->session, PARC_REFUSE_BUSY);   /* S2 */
        }
        /* ENDING: dropped; the bridge repeats its HELLO in 0.2 s (H1), by then the target is IDLE */
        break;
    case PARC_START:
    case PARC_COMMAND:
        refuse(t, from, m->session, PARC_REFUSE_NO_SESSION);  /* S4 */
        break;
    default:
        break;   /* BYE of another session: dropped */
    }
}

void parc_target_receive(parc_target *t, const uint8_t *data, uint32_t size, const parc_addr *from)
{
    uint64_t now = t->hal.now_ns(t->hal.ctx);
    parc_msg m;
    parc_check check = parc_decode(data, size, PARC_TARGET_SIDE, &m);
    if (check != PARC_OK) {
        if (in_session(t)) {
            t->stats.bad_datagrams++;   /* N6 */
        } else {
            t->bad_outside_session++;
        }
        if (check == PARC_F4_VERSION) {
            refuse(t, from, 0, PARC_REFUSE_VERSION);   /* H7 */
        }
        return;
    }
    if (m.session == 0) {
        return;   /* S1: no session is 0 */
    }
    if (in_session(t) && m.session == t->session && from->host == t->peer.host && from->port == t->peer.port) {
        of_open_session(t, &m, now);
    } else {
        of_other_session(t, &m, from, now);
    }
}

/* --- timed work ------------------------------------------------------------------------------ */

static uint64_t earliest(uint64_t a, uint64_t b)
{
    return a < b ? a : b;
}

static parc_deadline guard_due(parc_target *t, uint64_t now, uint64_t other)
{
    if (now >= t->next_guard_ns) {
        parc_guard(t, now);
        uint64_t period = t->state == PARC_IDLE ? t->cfg.period_ns : t->period_ns;
        t->next_guard_ns += period;
        if (t->next_guard_ns <= now) {
            t->next_guard_ns = now + period;
        }
    }
    parc_deadline d = {earliest(t->next_guard_ns, other), false, 0};
    return d;
}

static parc_deadline poll_ending(parc_target *t, uint64_t now)
{
    if (now >= t->ended_ns + (uint64_t)t->copies_sent * PARC_COPY_SPACING_NS) {
        send_end_copy(t);
        if (t->copies_sent == 3) {   /* X4 */
            t->state = PARC_IDLE;
            t->sessions_closed++;
            return guard_due(t, now, UINT64_MAX);
        }
    }
    return guard_due(t, now, t->ended_ns + (uint64_t)t->copies_sent * PARC_COPY_SPACING_NS);
}

/* RUNNING in real time: the tick when it is due, then the next one */
static parc_deadline poll_ticks(parc_target *t, uint64_t now, uint64_t timeout)
{
    uint64_t due = t->t0_ns + (uint64_t)t->next_tick * t->period_ns;
    if (now < due) {
        parc_deadline d = {earliest(due, timeout), false, 0};
        return d;
    }
    parc_realtime_tick(t, now);
    parc_deadline d = t->state == PARC_ENDING ? poll_ending(t, now) : (parc_deadline){0, false, 0};
    if (t->state == PARC_RUNNING) {
        d.at_ns = earliest(t->t0_ns + (uint64_t)t->next_tick * t->period_ns, timeout);
    }
    d.ticked = true;
    d.tick_late_ns = now - due;
    return d;
}

parc_deadline parc_target_poll(parc_target *t)
{
    uint64_t now = t->hal.now_ns(t->hal.ctx);
    if (t->state == PARC_IDLE) {
        return guard_due(t, now, UINT64_MAX);
    }
    if (t->state == PARC_ENDING) {
        return poll_ending(t, now);
    }
    uint64_t timeout = t->last_heard_ns + t->cfg.session_timeout_ns;
    if (now >= timeout) {
        parc_end_session(t, PARC_BYE_ERROR);   /* S6 */
        return poll_ending(t, now);
    }
    if (t->state == PARC_RUNNING && t->mode == PARC_MODE_REALTIME) {
        return poll_ticks(t, now, timeout);
    }
    if (t->state == PARC_WAITING || t->state == PARC_RUNNING) {   /* R1, L3 */
        if (now >= t->waiting_sent_ns + PARC_RESEND_NS) {
            parc_resend_waiting(t, now);
        }
        timeout = earliest(timeout, t->waiting_sent_ns + PARC_RESEND_NS);
    }
    if (t->state == PARC_RUNNING) {
        parc_deadline d = {timeout, false, 0};   /* lockstep: simulated time stands still */
        return d;
    }
    return guard_due(t, now, timeout);
}
