/* parc-target's options: each checked on its own with a sentence naming it, then together. */
#define _POSIX_C_SOURCE 200809L

#include "target_options.h"

#include <arpa/inet.h>
#include <math.h>
#include <netdb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

#define DEFAULT_LISTEN "127.0.0.1:5800"
#define IDENTITY "pneumatic_arc parc-target 1.0"   /* at most 32 bytes (WELCOME) */

static void usage(FILE *out)
{
    fprintf(out,
        "usage: parc-target [--listen HOST:PORT] [--mode {realtime,lockstep,any}] [--period-ns NS]\n"
        "                   [--periods N] [--watchdog-ms MS] [--max-pressure-pa PA] [--stats FILE]\n"
        "                   [--sessions N] [--session-timeout-s S] [--realtime-priority P]\n"
        "\n"
        "The reference rig target in C (docs/rig_protocol.md, version 2) with an in-memory rig behind it.\n"
        "\n"
        "  --listen HOST:PORT     UDP address to serve (port 0: any free port; the address is printed);\n"
        "                         default " DEFAULT_LISTEN "\n"
        "  --mode MODE            the mode it serves: realtime (default), lockstep, or any\n"
        "  --period-ns NS         the period it samples on (default 1000000: 1 kHz)\n"
        "  --periods N            the periods a session runs (WELCOME's N); 0 (default): until the bridge's BYE\n"
        "  --watchdog-ms MS       longest watchdog accepted from the bridge (1..1000, default 50): no valid\n"
        "                         command for this long, safe state\n"
        "  --max-pressure-pa PA   the target's own hard limit on either chamber [Pa abs]: above it the valve\n"
        "                         vents (default 900000; 0: none)\n"
        "  --stats FILE           write each session's statistics here (JSON)\n"
        "  --sessions N           sessions to serve, then exit 0 (default 1; 0: until SIGINT or SIGTERM)\n"
        "  --session-timeout-s S  end a session whose bridge is silent this long (2..3600, default 10)\n"
        "  --realtime-priority P  SCHED_FIFO priority of the target's loop (1-98, needs root), memory\n"
        "                         locked; 0 (default): off\n");
}

static void fail(const char *sentence, const char *option, const char *value)
{
    fprintf(stderr, "parc-target: %s %s (got '%s').\n", option, sentence, value);
    exit(2);
}

static unsigned long integer(const char *option, const char *text, unsigned long lowest, unsigned long highest,
                             const char *sentence)
{
    char *end = NULL;
    if (text[0] == '-' || text[0] == '\0') {
        fail(sentence, option, text);
    }
    unsigned long v = strtoul(text, &end, 10);
    if (*end != '\0' || v < lowest || v > highest) {
        fail(sentence, option, text);
    }
    return v;
}

/* HOST:PORT with HOST an IPv4 address or a name that resolves to one */
static void parse_listen(const char *text, target_options *o)
{
    const char *colon = strrchr(text, ':');
    char host[256];
    if (colon == NULL || colon == text || (size_t)(colon - text) >= sizeof host) {
        fail("takes HOST:PORT, an IPv4 address or name and a port", "--listen", text);
    }
    memcpy(host, text, (size_t)(colon - text));
    host[colon - text] = '\0';
    o->listen_port = (uint16_t)integer("--listen", colon + 1, 0, 65535, "takes a port within 0..65535");
    struct addrinfo hints, *found = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    if (getaddrinfo(host, NULL, &hints, &found) != 0 || found == NULL) {
        fail("names no IPv4 address of this machine (give an address such as 127.0.0.1)", "--listen", text);
    }
    o->listen_host = ntohl(((struct sockaddr_in *)(void *)found->ai_addr)->sin_addr.s_addr);
    freeaddrinfo(found);
    o->listen_text = text;
}

static double pressure(const char *text)
{
    char *end = NULL;
    double v = strtod(text, &end);
    const char *sentence = "takes 0 (no limit) or a pressure within 120000..1e8 Pa abs";
    if (end == text || *end != '\0' || !(v == 0.0 || (v >= 1.2e5 && v <= 1e8))) {
        fail(sentence, "--max-pressure-pa", text);
    }
    return v;
}

static void parse_mode(const char *text, target_options *o)
{
    if (strcmp(text, "realtime") == 0) {
        o->cfg.modes = PARC_SERVES_REALTIME;
    } else if (strcmp(text, "lockstep") == 0) {
        o->cfg.modes = PARC_SERVES_LOCKSTEP;
    } else if (strcmp(text, "any") == 0) {
        o->cfg.modes = PARC_SERVES_REALTIME | PARC_SERVES_LOCKSTEP;
    } else {
        fail("takes realtime, lockstep or any", "--mode", text);
    }
}

static void defaults(target_options *o)
{
    memset(o, 0, sizeof *o);
    parse_listen(DEFAULT_LISTEN, o);
    o->sessions = 1;
    parc_target_config c = {
        .period_ns = 1000000u, .modes = PARC_SERVES_REALTIME, .watchdog_limit_ms = 50u,
        .min_voltage_v = 0.0, .max_voltage_v = 10.0, .max_pressure_pa = 900000.0, .vent_voltage_v = 0.0,
        .power_up_voltage_a_v = 5.0, .power_up_voltage_b_v = 5.0, .periods = 0u,
        .session_timeout_ns = 10000000000u, .identity = IDENTITY};
    o->cfg = c;
}

/* one option and its value; returns 0 when the name is not an option that takes a value */
static int take(const char *name, const char *value, target_options *o)
{
    if (strcmp(name, "--listen") == 0) {
        parse_listen(value, o);
    } else if (strcmp(name, "--mode") == 0) {
        parse_mode(value, o);
    } else if (strcmp(name, "--period-ns") == 0) {
        o->cfg.period_ns = (uint32_t)integer(name, value, 10000, 1000000000, "takes an integer within 10000..1e9 ns");
    } else if (strcmp(name, "--periods") == 0) {
        o->cfg.periods = (uint32_t)integer(name, value, 0, 4294967295u, "takes an integer, 0 for until BYE");
    } else if (strcmp(name, "--watchdog-ms") == 0) {
        o->cfg.watchdog_limit_ms = (uint32_t)integer(name, value, 1, 1000, "takes an integer within 1..1000 ms");
    } else if (strcmp(name, "--max-pressure-pa") == 0) {
        o->cfg.max_pressure_pa = pressure(value);
    } else if (strcmp(name, "--stats") == 0) {
        o->stats_path = value;
    } else if (strcmp(name, "--sessions") == 0) {
        o->sessions = (uint32_t)integer(name, value, 0, 4294967295u, "takes an integer, 0 for until a signal");
    } else if (strcmp(name, "--session-timeout-s") == 0) {
        o->cfg.session_timeout_ns = 1000000000u * integer(name, value, 2, 3600, "takes an integer within 2..3600 s");
    } else if (strcmp(name, "--realtime-priority") == 0) {
        o->realtime_priority = (int)integer(name, value, 0, 98, "takes an integer within 0..98 (0: off)");
    } else {
        return 0;
    }
    return 1;
}

void target_options_parse(int argc, char **argv, target_options *o)
{
    defaults(o);
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            usage(stdout);
            exit(0);
        }
        const char *arg = argv[i];
        char name[64];
        const char *eq = strchr(arg, '=');
        const char *value = NULL;
        size_t len = eq != NULL ? (size_t)(eq - arg) : strlen(arg);
        if (len >= sizeof name) {
            len = sizeof name - 1;
        }
        memcpy(name, arg, len);
        name[len] = '\0';
        value = eq != NULL ? eq + 1 : (i + 1 < argc ? argv[++i] : NULL);
        if (value == NULL || !take(name, value, o)) {
            fprintf(stderr, "parc-target: unknown option or missing value '%s'; see parc-target --help.\n", arg);
            exit(2);
        }
    }
    if ((uint64_t)o->cfg.watchdog_limit_ms * 1000000u < o->cfg.period_ns) {
        char text[24];
        snprintf(text, sizeof text, "%u", (unsigned)o->cfg.watchdog_limit_ms);
        fail("must be at least one period (--period-ns)", "--watchdog-ms", text);
    }
}
