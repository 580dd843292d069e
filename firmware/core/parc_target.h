/* The target's side of the rig protocol (docs/reference/rig_sessions.md): the session state machine
 * (H, S, X), the sample clock (R, L), command validity (C), the watchdog (W), the hard pressure limit
 * (V) and the statistics (N). One struct, allocated by the port (statically on a board), no heap. */
#ifndef PARC_TARGET_H
#define PARC_TARGET_H

#include <stdbool.h>
#include <stdint.h>

#include "parc_hal.h"
#include "parc_wire.h"

/* N9's latencies in bins of 10 us; a latency beyond the last bin counts in it */
#ifndef PARC_LATENCY_BINS
#define PARC_LATENCY_BINS 8192u
#endif
#define PARC_LATENCY_BIN_NS 10000u
/* first-send times of the newest samples, for N9 on a command answering an older one */
#define PARC_SENT_RING 256u
/* the newest watchdog trips kept for the port's report */
#define PARC_TRIP_LOG 32u

#define PARC_RESEND_NS 50000000u        /* R1, L3: sample 0 and a waiting lockstep sample, every 50 ms */
#define PARC_COPY_SPACING_NS 10000000u  /* X3: the three STATS/BYE copies, 10 ms apart */
#define PARC_MIN_SESSION_TIMEOUT_NS 2000000000u  /* S6: 2 s or more */

enum { PARC_SERVES_REALTIME = 1u, PARC_SERVES_LOCKSTEP = 2u };

typedef struct {
    uint32_t period_ns;            /* the one period the target samples on (H2) */
    uint8_t modes;                 /* PARC_SERVES_*: a real rig serves real time only */
    uint32_t watchdog_limit_ms;    /* the longest watchdog it accepts (H2) */
    double min_voltage_v;          /* the valve range it takes (C4), 0 <= min < max <= 10 (H3) */
    double max_voltage_v;
    double max_pressure_pa;        /* hard limit on either chamber [Pa abs]; 0: none (V1) */
    double vent_voltage_v;         /* what a valve is held at to vent its chamber (V1) */
    double power_up_voltage_a_v;   /* the firmware's own safe voltages, before any session (W6) */
    double power_up_voltage_b_v;
    uint32_t periods;              /* WELCOME's N; 0: until the bridge's BYE (R6) */
    uint64_t session_timeout_ns;   /* S6, at least 2 s */
    const char *identity;          /* make, model, firmware: at most 32 bytes of UTF-8 are sent */
} parc_target_config;

typedef enum {
    PARC_IDLE = 0,
    PARC_OPEN,       /* WELCOME sent, START awaited */
    PARC_WAITING,    /* sample 0 sent, its valid command awaited */
    PARC_RUNNING,
    PARC_ENDING      /* the three STATS/BYE copies going out */
} parc_state;

/* what the valves did over one period, as the next sample reports it (R7) */
typedef struct {
    int32_t applied_index;
    double valve_a_v;
    double valve_b_v;
    uint32_t status;   /* bits 0, 2 and 5 */
} parc_period_record;

typedef struct {
    uint32_t period;       /* the tick's index */
    uint64_t reaction_ns;  /* from the last valid command's acceptance to the tick */
    uint64_t at_ns;        /* the tick, on the HAL's clock */
} parc_trip;

/* a closed session, for the port's log and statistics file */
typedef struct {
    uint32_t session;
    uint8_t mode;
    uint8_t end_reason;        /* X1 */
    uint32_t period_ns;
    uint32_t watchdog_ms;
    parc_stats stats;          /* what STATS sent */
    uint32_t venting_periods;
    uint64_t watchdog_reaction_max_ns;
    uint32_t trips_logged;     /* entries of trips[] in order, oldest first */
    parc_trip trips[PARC_TRIP_LOG];
    uint32_t ticks;            /* real-time ticks taken */
    uint64_t started_ns;       /* T0 on the HAL's clock, 0 when the session never ran */
    uint64_t ended_ns;
} parc_report;

typedef struct {
    /* set by parc_target_init */
    parc_target_config cfg;
    parc_hal hal;
    parc_link link;
    parc_state state;
    uint32_t tx_sequence;              /* E7: datagrams sent since power-up */
    uint32_t last_closed;              /* S3 */
    uint32_t bad_outside_session;      /* N6's count outside sessions, since power-up */
    uint32_t sessions_closed;
    double idle_voltage_a_v;           /* W6: what IDLE holds */
    double idle_voltage_b_v;
    uint64_t next_guard_ns;            /* V1 outside the running periods */
    parc_reading newest;               /* the newest reading, for V1 */

    /* the open session */
    uint32_t session;
    parc_addr peer;
    uint8_t mode;
    uint64_t period_ns;
    uint64_t watchdog_ns;
    double safe_a_v;
    double safe_b_v;
    uint64_t last_heard_ns;            /* S6 */
    parc_sample waiting;               /* the newest sample sent: its payload is re-sent as is */
    uint64_t waiting_sent_ns;          /* its last sending (R1, L3) */
    uint64_t sent_at_ns[PARC_SENT_RING];
    uint32_t sent_index[PARC_SENT_RING];
    bool has_command;
    parc_command command;              /* the newest valid command (C1) */
    uint64_t command_at_ns;
    bool fresh;                        /* a valid command since the newest sample's first sending (N3) */
    uint64_t t0_ns;                    /* R2 */
    uint64_t lockstep_base_ns;         /* lockstep: the simulated clock at sample 0 */
    uint32_t next_tick;
    bool watchdog_held;                /* W1 at the tick before (W2) */
    parc_period_record period;         /* the period now running */

    /* the statistics (N1-N9) and the report */
    parc_stats stats;
    uint32_t latency_bins[PARC_LATENCY_BINS];
    uint32_t latencies;
    parc_report report;

    /* ENDING: STATS and BYE frozen, the copies sent so far */
    parc_msg end_stats;
    parc_msg end_bye;
    uint32_t copies_sent;
    uint64_t ended_ns;
} parc_target;

/* what parc_target_poll did and when to call it next. ticked: it took a real-time tick, tick_late_ns
 * after the tick was due (the target's own lateness, measured as a bare loop measures its wake-ups) */
typedef struct {
    uint64_t at_ns;
    bool ticked;
    uint64_t tick_late_ns;
} parc_deadline;

/* the name of the first field of cfg that is out of range, NULL when all hold */
const char *parc_target_config_error(const parc_target_config *cfg);

/* power-up: IDLE, the valves at the configured safe voltages (W6) */
void parc_target_init(parc_target *t, const parc_target_config *cfg, const parc_hal *hal, const parc_link *link);

/* one received datagram, from its sender's address */
void parc_target_receive(parc_target *t, const uint8_t *data, uint32_t size, const parc_addr *from);

/* the timed work that is due (ticks, re-sends, timeouts, the ending's copies); returns when to call
 * again, or sooner when a datagram comes */
parc_deadline parc_target_poll(parc_target *t);

/* a fault of the board's own: the open session ends with BYE 2 (X1) */
void parc_target_fault(parc_target *t);

#endif
