/* parc-target: the reference rig target on POSIX, with the in-memory rig (firmware/sim) behind it.
 *
 * One thread does everything, in the order the core needs: it waits for a datagram with pselect
 * until shortly before the core's next deadline, then sleeps the rest with clock_nanosleep to the
 * absolute CLOCK_MONOTONIC deadline, takes what came meanwhile, and lets the core do the due work
 * (a tick, a re-send, a timeout). A command is therefore taken the moment it comes, except in the
 * last WAKE_MARGIN_NS before a tick, where it is taken just after the wake-up and still counts for
 * that tick. One thread needs no lock around the core and is the shape of a board's main loop. */
#define _POSIX_C_SOURCE 200809L

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <unistd.h>

#include "parc_target.h"
#include "posix_rt.h"
#include "sim_plant.h"
#include "stats_file.h"
#include "target_options.h"

#define WAKE_MARGIN_NS 100000u   /* pselect stops this long before a deadline; clock_nanosleep does the rest */
#define DRAIN_LIMIT 64           /* datagrams taken per wake-up at most */
#define RECEIVE_BUFFER_BYTES (256 * 1024)

static volatile sig_atomic_t stop_signal = 0;
static parc_target target;   /* static: its latency histogram is large for a stack */
static sim_plant plant;
static lateness ticks;
static int sock = -1;

static void on_signal(int sig)
{
    stop_signal = sig;
}

static uint64_t clock_now(void *ctx)
{
    (void)ctx;
    return posix_now_ns();
}

static void udp_send(void *ctx, const parc_addr *to, const uint8_t *data, uint32_t size)
{
    (void)ctx;
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_addr.s_addr = htonl(to->host);
    sa.sin_port = htons(to->port);
    (void)sendto(sock, data, size, MSG_DONTWAIT, (struct sockaddr *)&sa, sizeof sa);   /* lost like on a wire */
}

/* every datagram waiting on the socket, to the core, with its sender */
static void drain(void)
{
    uint8_t buf[2048];
    for (int i = 0; i < DRAIN_LIMIT; i++) {
        struct sockaddr_in from;
        socklen_t len = sizeof from;
        ssize_t n = recvfrom(sock, buf, sizeof buf, MSG_DONTWAIT, (struct sockaddr *)&from, &len);
        if (n < 0) {
            if (errno == EINTR) {
                continue;
            }
            return;   /* EAGAIN: nothing more */
        }
        parc_addr addr = {ntohl(from.sin_addr.s_addr), ntohs(from.sin_port)};
        parc_target_receive(&target, buf, (uint32_t)n, &addr);
    }
}

static int open_socket(const target_options *o, uint16_t *port)
{
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) {
        return -1;
    }
    int size = RECEIVE_BUFFER_BYTES;
    (void)setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &size, sizeof size);
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_addr.s_addr = htonl(o->listen_host);
    sa.sin_port = htons(o->listen_port);
    socklen_t len = sizeof sa;
    if (bind(fd, (struct sockaddr *)&sa, sizeof sa) != 0 || getsockname(fd, (struct sockaddr *)&sa, &len) != 0) {
        close(fd);
        return -1;
    }
    *port = ntohs(sa.sin_port);
    return fd;
}

/* until the deadline: datagrams as they come, then the absolute sleep; signals only wake pselect */
static void wait_until(parc_deadline d, const sigset_t *open_mask)
{
    uint64_t now = posix_now_ns();
    if (d.at_ns > now + WAKE_MARGIN_NS) {
        uint64_t span = d.at_ns - WAKE_MARGIN_NS - now;
        struct timespec ts = {(time_t)(span / 1000000000u), (long)(span % 1000000000u)};
        fd_set readable;
        FD_ZERO(&readable);
        FD_SET(sock, &readable);
        if (pselect(sock + 1, &readable, NULL, NULL, &ts, open_mask) != 0) {
            drain();   /* a datagram, or a signal: back to the core first */
            return;
        }
    }
    if (d.at_ns > posix_now_ns()) {
        posix_sleep_until(d.at_ns);
    }
    drain();
}

static void session_closed(const target_options *o)
{
    const parc_report *r = &target.report;
    const parc_stats *s = &r->stats;
    printf("parc-target: session %s: %u periods, %u commands applied, %u missed, %u in the safe state, "
           "%u watchdog trips, %u bad datagrams; tick lateness p99 %.0f us, max %.1f us\n",
           r->end_reason == PARC_BYE_FINISHED ? "finished" : (r->end_reason == PARC_BYE_STOPPED ? "stopped" : "ended"),
           (unsigned)s->periods, (unsigned)s->commands_applied, (unsigned)s->missed_periods,
           (unsigned)s->safe_state_periods, (unsigned)s->watchdog_trips, (unsigned)s->bad_datagrams,
           lateness_percentile_us(&ticks, 99.0), (double)ticks.max_ns / 1000.0);
    fflush(stdout);
    stats_context c = {o->cfg.identity, o->realtime_priority, target.bad_outside_session};
    if (o->stats_path != NULL && stats_save(o->stats_path, r, &ticks, &c) != 0) {
        fprintf(stderr, "parc-target: cannot write the statistics to %s; check the folder.\n", o->stats_path);
    }
    lateness_reset(&ticks);
}

static void session_running(void)
{
    printf("parc-target: session %u running (%s, period %u ns, watchdog %u ms)\n", (unsigned)target.session,
           target.mode == PARC_MODE_LOCKSTEP ? "lockstep" : "realtime", (unsigned)target.period_ns,
           (unsigned)(target.watchdog_ns / 1000000u));
    fflush(stdout);
}

static void serve(const target_options *o, const sigset_t *open_mask)
{
    uint32_t seen = 0;
    int stopping = 0;
    parc_state before = PARC_IDLE;
    for (;;) {
        parc_deadline d = parc_target_poll(&target);
        if (d.ticked) {
            lateness_add(&ticks, d.tick_late_ns);
        }
        if (target.state == PARC_RUNNING && before != PARC_RUNNING) {
            session_running();
        }
        before = target.state;
        if (target.sessions_closed != seen) {
            seen = target.sessions_closed;
            session_closed(o);
            if (o->sessions != 0 && seen >= o->sessions) {
                return;
            }
        }
        if (stop_signal && !stopping) {
            stopping = 1;
            parc_target_fault(&target);   /* BYE 2 and the safe state; the copies still go out */
            continue;
        }
        if (stopping && target.state == PARC_IDLE) {
            return;
        }
        wait_until(d, open_mask);
    }
}

int main(int argc, char **argv)
{
    target_options o;
    target_options_parse(argc, argv, &o);
    if (o.stats_path != NULL && !stats_path_writable(o.stats_path)) {
        fprintf(stderr, "parc-target: cannot write the statistics file %s; give a path in a folder that exists.\n",
                o.stats_path);
        return 2;
    }
    const char *bad = parc_target_config_error(&o.cfg);
    if (bad != NULL) {
        fprintf(stderr, "parc-target: the configuration's %s is out of range; see parc-target --help.\n", bad);
        return 2;
    }
    uint16_t port = 0;
    sock = open_socket(&o, &port);
    if (sock < 0) {
        fprintf(stderr, "parc-target: cannot listen on %s (%s); give another --listen address or port.\n",
                o.listen_text, strerror(errno));
        return 2;
    }
    if (o.realtime_priority > 0) {
        const char *why = posix_realtime(o.realtime_priority);
        if (why != NULL) {
            fprintf(stderr, "parc-target: %s.\n", why);
            return 2;
        }
    }
    sigset_t blocked, open_mask;
    sigemptyset(&blocked);
    sigaddset(&blocked, SIGINT);
    sigaddset(&blocked, SIGTERM);
    sigprocmask(SIG_BLOCK, &blocked, &open_mask);   /* signals arrive only in pselect */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    sim_plant_init(&plant);
    parc_hal hal;
    sim_plant_hal(&plant, clock_now, &hal);
    parc_link link = {NULL, udp_send};
    parc_target_init(&target, &o.cfg, &hal, &link);
    lateness_reset(&ticks);
    const char *modes[] = {"", "realtime", "lockstep", "realtime or lockstep"};
    struct in_addr host = {htonl(o.listen_host)};
    char length[48] = "sessions until the bridge's BYE";
    if (o.cfg.periods != 0) {
        snprintf(length, sizeof length, "sessions of %u periods", (unsigned)o.cfg.periods);
    }
    printf("parc-target: listening on udp://%s:%u (%s, period %u ns, %s, watchdog up to %u ms)\n", inet_ntoa(host),
           (unsigned)port, length, (unsigned)o.cfg.period_ns, modes[o.cfg.modes], (unsigned)o.cfg.watchdog_limit_ms);
    fflush(stdout);
    serve(&o, &open_mask);
    close(sock);
    return 0;
}
