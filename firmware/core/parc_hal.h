/* What the core needs from a board: four functions of the hardware and one of the link. A port
 * fills these structs; the core calls them from the one context that calls parc_target_receive and
 * parc_target_poll, never from two at once. */
#ifndef PARC_HAL_H
#define PARC_HAL_H

#include <stdint.h>

/* One reading of the sensors, SI units, absolute pressures (the SAMPLE's fields) */
typedef struct {
    double pressure_a_pa;
    double pressure_b_pa;
    double supply_pressure_pa;
    double position_m;          /* 0 at chamber A's end stop, growing toward chamber B */
    double velocity_m_per_s;
    uint8_t fault;              /* non-zero: a reading is not valid by the board's own diagnosis */
} parc_reading;

/* The hardware. t_ns is the time the core acts at: the board's clock (now_ns) in real time, the
 * simulated time in lockstep. A board ignores it; a simulator integrates its model up to it. */
typedef struct {
    void *ctx;
    /* monotonic time [ns]; never goes back */
    uint64_t (*now_ns)(void *ctx);
    /* read all five sensors */
    void (*read_sensors)(void *ctx, uint64_t t_ns, parc_reading *out);
    /* drive both valves, 0..10 V, from now until the next call */
    void (*write_valves)(void *ctx, uint64_t t_ns, double valve_a_v, double valve_b_v);
    /* put both valves in the safe state, holding these voltages (a board with a hardware safe path,
     * a relay or a de-energised output stage, takes it here) */
    void (*safe_state)(void *ctx, uint64_t t_ns, double valve_a_v, double valve_b_v);
} parc_hal;

/* An IPv4 address and port (E1), host byte order: the core only compares and hands it back */
typedef struct {
    uint32_t host;
    uint16_t port;
} parc_addr;

/* The link: send one datagram to an address, without blocking (a full buffer drops it, as the
 * network may) */
typedef struct {
    void *ctx;
    void (*send)(void *ctx, const parc_addr *to, const uint8_t *data, uint32_t size);
} parc_link;

#endif
