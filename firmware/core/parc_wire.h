/* The rig protocol, version 2, on the wire (docs/rig_protocol.md, rules E and F): the datagrams as
 * fixed structs, their little-endian encoding and decoding, the table CRC-32, and the receiver's
 * checks F1-F9 in the document's order. Portable C99: no heap, no OS calls, no struct casts of the
 * wire; the only floating point is the f64 fields the datagrams carry, copied bit for bit. */
#ifndef PARC_WIRE_H
#define PARC_WIRE_H

#include <stddef.h>
#include <stdint.h>

#define PARC_VERSION 2u
#define PARC_HEADER_SIZE 12u      /* magic, version, type, flags, sequence */
#define PARC_CRC_SIZE 4u
#define PARC_MAX_SIZE 96u         /* SAMPLE, the largest datagram */
#define PARC_IDENTITY_SIZE 32u    /* WELCOME's identity field */
#define PARC_TEXT_SIZE 64u        /* REFUSE's sentence */

/* header byte 6 */
typedef enum {
    PARC_HELLO = 1,
    PARC_WELCOME = 2,
    PARC_REFUSE = 3,
    PARC_START = 4,
    PARC_SAMPLE = 5,
    PARC_COMMAND = 6,
    PARC_BYE = 7,
    PARC_STATS = 8
} parc_type;

/* what the decoder found: PARC_OK or the first of F1-F9 that failed (the value is the rule's number) */
typedef enum {
    PARC_OK = 0,
    PARC_F1_SHORT = 1,
    PARC_F2_MAGIC = 2,
    PARC_F3_CRC = 3,
    PARC_F4_VERSION = 4,
    PARC_F5_TYPE = 5,
    PARC_F6_SIZE = 6,
    PARC_F7_FLAGS = 7,
    PARC_F8_CODE = 8,
    PARC_F9_SIDE = 9
} parc_check;

/* the receiver, for F9: a target receives HELLO, START, COMMAND, BYE; a bridge the others and BYE */
typedef enum { PARC_ANY_SIDE = 0, PARC_TARGET_SIDE = 1, PARC_BRIDGE_SIDE = 2 } parc_side;

/* REFUSE reasons (H2, H7, S2, S4) */
enum {
    PARC_REFUSE_VERSION = 1,
    PARC_REFUSE_PERIOD = 2,
    PARC_REFUSE_MODE = 3,
    PARC_REFUSE_BUSY = 4,
    PARC_REFUSE_NO_SESSION = 5,
    PARC_REFUSE_WATCHDOG = 6,
    PARC_REFUSE_SAFE_VOLTAGE = 7
};

/* BYE reasons (X1) and HELLO modes */
enum { PARC_BYE_FINISHED = 0, PARC_BYE_STOPPED = 1, PARC_BYE_ERROR = 2 };
enum { PARC_MODE_REALTIME = 0, PARC_MODE_LOCKSTEP = 1 };

/* SAMPLE status bits and COMMAND flags */
enum {
    PARC_STATUS_SAFE = 1u,
    PARC_STATUS_INTERLOCK = 2u,
    PARC_STATUS_VENTING = 4u,
    PARC_STATUS_SENSOR_FAULT = 8u,
    PARC_STATUS_OVERRUN = 16u,
    PARC_STATUS_WATCHDOG = 32u
};
#define PARC_COMMAND_SAFE 1u

typedef struct {
    uint8_t mode;
    uint32_t period_ns;
    uint32_t watchdog_ms;
    double safe_voltage_a_v;
    double safe_voltage_b_v;
} parc_hello;

typedef struct {
    uint32_t period_ns;
    uint32_t watchdog_ms;
    uint32_t periods;
    double min_voltage_v;
    double max_voltage_v;
    double max_pressure_pa;
    uint8_t identity[PARC_IDENTITY_SIZE];   /* UTF-8, NUL after the text (E5) */
} parc_welcome;

typedef struct {
    uint8_t reason;
    uint16_t target_version;
    uint8_t text[PARC_TEXT_SIZE];           /* UTF-8, NUL after the text (E5) */
} parc_refuse;

typedef struct {
    uint32_t index;
    uint64_t target_time_ns;
    double pressure_a_pa;
    double pressure_b_pa;
    double supply_pressure_pa;
    double position_m;
    double velocity_m_per_s;
    uint32_t status;
    int32_t applied_index;
    double applied_valve_a_v;
    double applied_valve_b_v;
} parc_sample;

typedef struct {
    uint32_t answers;
    double valve_a_v;
    double valve_b_v;
    uint8_t flags;
} parc_command;

typedef struct {
    uint8_t reason;
} parc_bye;

typedef struct {
    uint32_t periods;
    uint32_t commands_applied;
    uint32_t missed_periods;
    uint32_t safe_state_periods;
    uint32_t watchdog_trips;
    uint32_t bad_datagrams;
    uint32_t stale_commands;
    uint32_t overruns;
    uint32_t latency_p50_us;
    uint32_t latency_p99_us;
} parc_stats;

/* One datagram. Every type carries the session at offset 12, so it sits beside the header; START
 * has nothing else. The encoder writes version 2 and flags 0 whatever these fields hold. */
typedef struct {
    uint16_t version;
    uint8_t type;
    uint8_t flags;
    uint32_t sequence;
    uint32_t session;
    union {
        parc_hello hello;
        parc_welcome welcome;
        parc_refuse refuse;
        parc_sample sample;
        parc_command command;
        parc_bye bye;
        parc_stats stats;
    } u;
} parc_msg;

/* E8: the CRC of IEEE 802.3 and zlib (register 0xFFFFFFFF, final XOR); "123456789" -> 0xCBF43926 */
uint32_t parc_crc32(const uint8_t *data, size_t size);

/* E2: the size of a datagram of this type, 0 for a type version 2 does not define */
size_t parc_size_of(uint8_t type);

/* F1-F9 on a received datagram; on PARC_OK *out holds it. On PARC_F4_VERSION the header fields of
 * *out (version, type, sequence) are filled, so the receiver can answer by H7. */
parc_check parc_decode(const uint8_t *data, size_t size, parc_side receiver, parc_msg *out);

/* The datagram's bytes, CRC included, into out (at least parc_size_of(type) bytes); returns the
 * size written, 0 for an unknown type or too small a buffer. A NaN is written as 0x7FF8000000000000
 * (E3). */
size_t parc_encode(const parc_msg *msg, uint8_t *out, size_t capacity);

/* E5: text into a fixed field, cut at a whole UTF-8 character, NUL to the end */
void parc_set_text(uint8_t *field, size_t field_size, const char *text);

#endif
