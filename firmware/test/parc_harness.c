/* The core and the in-memory rig behind a clock the caller sets and an outbox the caller empties:
 * what test/test_firmware.py drives through ctypes on libparc.so, one target per process. */
#include <string.h>

#include "parc_target.h"
#include "sim_plant.h"

#define OUTBOX 256u

typedef struct {
    uint8_t data[PARC_MAX_SIZE];
    uint32_t size;
    parc_addr to;
} sent;

static parc_target target;
static sim_plant plant;
static uint64_t clock_ns;
static sent outbox[OUTBOX];
static uint32_t outbox_head, outbox_count;

static uint64_t fake_now(void *ctx)
{
    (void)ctx;
    return clock_ns;
}

static void capture(void *ctx, const parc_addr *to, const uint8_t *data, uint32_t size)
{
    (void)ctx;
    if (outbox_count == OUTBOX || size > PARC_MAX_SIZE) {
        return;   /* a full outbox drops, as a full socket buffer would */
    }
    sent *s = &outbox[(outbox_head + outbox_count) % OUTBOX];
    memcpy(s->data, data, size);
    s->size = size;
    s->to = *to;
    outbox_count++;
}

/* a target at time start_ns with these limits; the rest as parc-target's defaults. Returns 0, or -1
 * when the configuration is refused. */
int harness_init(uint32_t period_ns, uint8_t modes, uint32_t watchdog_limit_ms, uint32_t periods,
                 double max_pressure_pa, uint64_t start_ns)
{
    parc_target_config cfg = {period_ns, modes, watchdog_limit_ms, 0.0, 10.0, max_pressure_pa, 0.0, 5.0, 5.0,
                              periods, 10000000000u, "parc harness"};
    if (parc_target_config_error(&cfg) != NULL) {
        return -1;
    }
    clock_ns = start_ns;
    outbox_head = outbox_count = 0;
    sim_plant_init(&plant);
    parc_hal hal;
    sim_plant_hal(&plant, fake_now, &hal);
    parc_link link = {NULL, capture};
    parc_target_init(&target, &cfg, &hal, &link);
    return 0;
}

void harness_set_time(uint64_t now_ns)
{
    clock_ns = now_ns;
}

void harness_receive(const uint8_t *data, uint32_t size, uint32_t host, uint16_t port)
{
    parc_addr from = {host, port};
    parc_target_receive(&target, data, size, &from);
}

/* the core's timed work at the harness's clock; returns the next deadline, *late_ns the lateness of
 * the tick it took (-1: none) */
uint64_t harness_poll(int64_t *late_ns)
{
    parc_deadline d = parc_target_poll(&target);
    *late_ns = d.ticked ? (int64_t)d.tick_late_ns : -1;
    return d.at_ns;
}

/* the oldest datagram the target sent, into out; returns its size, 0 when none is left */
uint32_t harness_take(uint8_t *out, uint32_t capacity, uint32_t *host, uint16_t *port)
{
    if (outbox_count == 0) {
        return 0;
    }
    sent *s = &outbox[outbox_head];
    outbox_head = (outbox_head + 1u) % OUTBOX;
    outbox_count--;
    uint32_t n = s->size < capacity ? s->size : capacity;
    memcpy(out, s->data, n);
    *host = s->to.host;
    *port = s->to.port;
    return n;
}

int harness_state(void)
{
    return (int)target.state;
}

/* the valves as the rig holds them: the voltages last written and whether they are in the safe state */
void harness_valves(double *valve_a_v, double *valve_b_v, int *safe)
{
    *valve_a_v = plant.command_a_v;
    *valve_b_v = plant.command_b_v;
    *safe = plant.safe_since_ns != 0;
}

/* the chambers' pressures, to set up V1 */
void harness_set_pressures(double pressure_a_pa, double pressure_b_pa)
{
    plant.pressure_a_pa = pressure_a_pa;
    plant.pressure_b_pa = pressure_b_pa;
}

/* sizeof(parc_msg), so a ctypes mirror of it can be checked against the compiler's layout */
uint32_t harness_msg_size(void)
{
    return (uint32_t)sizeof(parc_msg);
}
