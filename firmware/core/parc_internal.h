/* Between the core's files: the session machine (parc_target.c), the periods (parc_period.c) and the
 * counting (parc_count.c). Not for ports. */
#ifndef PARC_INTERNAL_H
#define PARC_INTERNAL_H

#include "parc_target.h"

/* parc_target.c */
void parc_send(parc_target *t, const parc_addr *to, parc_msg *msg);
void parc_end_session(parc_target *t, uint8_t reason);

/* parc_period.c */
void parc_send_sample_0(parc_target *t);
void parc_accept_command(parc_target *t, const parc_command *c, uint64_t now);
void parc_realtime_tick(parc_target *t, uint64_t now);
void parc_resend_waiting(parc_target *t, uint64_t now);
void parc_guard(parc_target *t, uint64_t now);

/* parc_count.c */
void parc_count_reset(parc_target *t);
void parc_count_latency(parc_target *t, uint64_t latency_ns);
void parc_count_trip(parc_target *t, uint32_t period, uint64_t reaction_ns, uint64_t at_ns);
void parc_note_sent(parc_target *t, uint32_t index, uint64_t at_ns);
bool parc_sent_at(const parc_target *t, uint32_t index, uint64_t *at_ns);
void parc_freeze_stats(parc_target *t);

#endif
