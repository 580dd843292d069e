/* A small pneumatic rig in memory, behind three of the HAL's four functions (the port gives the
 * clock): two proportional valves, a chamber each, a piston between them. It makes sessions run end
 * to end with plausible pressures; it is not the project's simulator and does not try to match it. */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#include <stdint.h>

#include "parc_hal.h"

typedef struct {
    /* chamber pressures [Pa abs], carriage position [m] and velocity [m/s] */
    double pressure_a_pa;
    double pressure_b_pa;
    double position_m;
    double velocity_m_per_s;
    /* the valves: the voltage commanded and the spool's, which follows it with a first-order lag */
    double command_a_v;
    double command_b_v;
    double spool_a_v;
    double spool_b_v;
    uint64_t time_ns;      /* the time the state is at */
    int started;
    uint32_t safe_calls;   /* safe_state calls, for tests */
    uint64_t safe_since_ns;   /* when the valves last went into the safe state; 0: not in it */
} sim_plant;

/* at rest: both chambers at 250 kPa abs, the carriage at chamber A's end stop, valves at 5 V */
void sim_plant_init(sim_plant *p);

/* integrate up to t_ns (a step back in time is ignored, a jump forward integrates at most 0.1 s) */
void sim_plant_advance(sim_plant *p, uint64_t t_ns);

/* the HAL's read_sensors, write_valves and safe_state on p (ctx = p); now_ns is the port's */
void sim_plant_hal(sim_plant *p, uint64_t (*now_ns)(void *ctx), parc_hal *out);

#endif
