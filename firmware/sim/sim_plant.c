/* The in-memory rig: per valve a charging (supply -> chamber) and a discharging (chamber -> exhaust)
 * orifice, a chamber each side of a rodless piston, explicit Euler in steps of 20 us. The laws are
 * those of docs/equations.md in their simplest form (constant flow coefficient, a linear area map). */
#include "sim_plant.h"

#include <math.h>

#define SUPPLY_PA 551325.0          /* 0.45 MPa gauge */
#define AMBIENT_PA 101325.0
#define TEMPERATURE_K 293.15
#define GAS_R 287.0                 /* J/(kg K) */
#define AREA_M2 4.909e-4            /* 25 mm bore */
#define STROKE_M 0.5
#define DEAD_VOLUME_M3 1.5e-5
#define MASS_KG 1.5
#define VISCOUS_NS_PER_M 60.0
#define COULOMB_N 20.0
#define COULOMB_SMOOTHING_M_PER_S 0.01
#define VALVE_MAX_AREA_M2 1.4e-5
#define VALVE_LEAK_AREA_M2 1.2e-7
#define VALVE_CENTRE_V 5.0
#define VALVE_DEAD_BAND_V 0.15
#define VALVE_TIME_CONSTANT_S 1.6e-3   /* 100 Hz spool */
#define FLOW_COEFFICIENT 0.7
#define CRITICAL_RATIO 0.30            /* ISO 6358 b */
#define LAMINAR_RATIO 0.999
#define CHOKED_MASS_FLOW 0.0404        /* C_m when choked [sqrt(K)/(m s)] */
#define HEAT_IN 1.4                    /* polytropic factors of Eq. (1) */
#define HEAT_OUT 1.0
#define HEAT_WORK 1.2
#define STEP_NS 20000u
#define LONGEST_JUMP_NS 100000000u

void sim_plant_init(sim_plant *p)
{
    sim_plant z = {250000.0, 250000.0, 0.0, 0.0, VALVE_CENTRE_V, VALVE_CENTRE_V, VALVE_CENTRE_V, VALVE_CENTRE_V,
                   0, 0, 0, 0};
    *p = z;
}

/* Eq. (3): C_m of the pressure ratio, choked up to b, elliptic to the laminar ratio, then linear to 0 */
static double mass_flow_factor(double ratio)
{
    if (ratio <= CRITICAL_RATIO) {
        return CHOKED_MASS_FLOW;
    }
    double r = ratio < LAMINAR_RATIO ? ratio : LAMINAR_RATIO;
    double s = (r - CRITICAL_RATIO) / (1.0 - CRITICAL_RATIO);
    double cm = CHOKED_MASS_FLOW * sqrt(1.0 - s * s);
    if (ratio > LAMINAR_RATIO) {
        cm *= ratio >= 1.0 ? 0.0 : (1.0 - ratio) / (1.0 - LAMINAR_RATIO);
    }
    return cm;
}

/* Eq. (2): q = A_e C_q C_m p_up / sqrt(T), from the higher pressure to the lower [kg/s] */
static double orifice(double area_m2, double p_up, double p_down)
{
    if (p_up <= p_down) {
        return 0.0;
    }
    return area_m2 * FLOW_COEFFICIENT * mass_flow_factor(p_down / p_up) * p_up / sqrt(TEMPERATURE_K);
}

/* the opening of one path: linear beyond the dead band, the leakage always */
static double path_area(double opening_v)
{
    double open = (opening_v - VALVE_DEAD_BAND_V) / (VALVE_CENTRE_V - VALVE_DEAD_BAND_V);
    open = open < 0.0 ? 0.0 : (open > 1.0 ? 1.0 : open);
    return VALVE_LEAK_AREA_M2 + VALVE_MAX_AREA_M2 * open;
}

/* Eq. (1) for one chamber: dp/dt = R T / V (a_in q_in - a_out q_out) - a p dV/dt / V */
static double chamber_rate(double p, double spool_v, double volume_m3, double volume_rate_m3_per_s)
{
    double q_in = orifice(path_area(spool_v - VALVE_CENTRE_V), SUPPLY_PA, p);
    double q_out = orifice(path_area(VALVE_CENTRE_V - spool_v), p, AMBIENT_PA);
    return GAS_R * TEMPERATURE_K / volume_m3 * (HEAT_IN * q_in - HEAT_OUT * q_out) -
           HEAT_WORK * p * volume_rate_m3_per_s / volume_m3;
}

static void step(sim_plant *p, double dt)
{
    double lag = dt / (VALVE_TIME_CONSTANT_S + dt);
    p->spool_a_v += lag * (p->command_a_v - p->spool_a_v);
    p->spool_b_v += lag * (p->command_b_v - p->spool_b_v);
    double v = p->velocity_m_per_s;
    double volume_a = DEAD_VOLUME_M3 + AREA_M2 * p->position_m;
    double volume_b = DEAD_VOLUME_M3 + AREA_M2 * (STROKE_M - p->position_m);
    double dpa = chamber_rate(p->pressure_a_pa, p->spool_a_v, volume_a, AREA_M2 * v);
    double dpb = chamber_rate(p->pressure_b_pa, p->spool_b_v, volume_b, -AREA_M2 * v);
    /* m dv/dt = (p_a - p_b) A - c v - F_c tanh(v / v_s) */
    double force = (p->pressure_a_pa - p->pressure_b_pa) * AREA_M2 - VISCOUS_NS_PER_M * v -
                   COULOMB_N * tanh(v / COULOMB_SMOOTHING_M_PER_S);
    p->pressure_a_pa += dpa * dt;
    p->pressure_b_pa += dpb * dt;
    p->velocity_m_per_s += force / MASS_KG * dt;
    p->position_m += v * dt;
    if (p->position_m <= 0.0 && p->velocity_m_per_s <= 0.0) {   /* the end stops */
        p->position_m = 0.0;
        p->velocity_m_per_s = 0.0;
    } else if (p->position_m >= STROKE_M && p->velocity_m_per_s >= 0.0) {
        p->position_m = STROKE_M;
        p->velocity_m_per_s = 0.0;
    }
}

void sim_plant_advance(sim_plant *p, uint64_t t_ns)
{
    if (!p->started) {
        p->started = 1;
        p->time_ns = t_ns;
        return;
    }
    if (t_ns <= p->time_ns) {
        return;
    }
    uint64_t span = t_ns - p->time_ns;
    if (span > LONGEST_JUMP_NS) {
        span = LONGEST_JUMP_NS;
    }
    while (span > 0) {
        uint64_t h = span < STEP_NS ? span : STEP_NS;
        step(p, (double)h * 1e-9);
        span -= h;
    }
    p->time_ns = t_ns;
}

static void read_sensors(void *ctx, uint64_t t_ns, parc_reading *out)
{
    sim_plant *p = ctx;
    sim_plant_advance(p, t_ns);
    out->pressure_a_pa = p->pressure_a_pa;
    out->pressure_b_pa = p->pressure_b_pa;
    out->supply_pressure_pa = SUPPLY_PA;
    out->position_m = p->position_m;
    out->velocity_m_per_s = p->velocity_m_per_s;
    out->fault = 0;
}

static void write_valves(void *ctx, uint64_t t_ns, double valve_a_v, double valve_b_v)
{
    sim_plant *p = ctx;
    sim_plant_advance(p, t_ns);
    p->command_a_v = valve_a_v;
    p->command_b_v = valve_b_v;
    p->safe_since_ns = 0;
}

static void safe_state(void *ctx, uint64_t t_ns, double valve_a_v, double valve_b_v)
{
    sim_plant *p = ctx;
    uint64_t since = p->safe_since_ns;
    write_valves(ctx, t_ns, valve_a_v, valve_b_v);
    p->safe_since_ns = since != 0 ? since : (t_ns != 0 ? t_ns : 1u);
    p->safe_calls++;
}

void sim_plant_hal(sim_plant *p, uint64_t (*now_ns)(void *ctx), parc_hal *out)
{
    out->ctx = p;
    out->now_ns = now_ns;
    out->read_sensors = read_sensors;
    out->write_valves = write_valves;
    out->safe_state = safe_state;
}
