/* The rig protocol's wire (docs/rig_protocol.md): CRC-32 (E8), fixed little-endian layouts (E2, E3)
 * and the receiver's checks in order (F1-F9). */
#include "parc_wire.h"

#include <string.h>

/* Entry i is the register after the byte i is shifted through it eight times by E8's loop
 * (XOR 0xEDB88320 whenever a 1 falls out): the byte-at-a-time form of the same CRC. */
static const uint32_t crc_table[256] = {
    0x00000000u, 0x77073096u, 0xEE0E612Cu, 0x990951BAu, 0x076DC419u, 0x706AF48Fu,
    0xE963A535u, 0x9E6495A3u, 0x0EDB8832u, 0x79DCB8A4u, 0xE0D5E91Eu, 0x97D2D988u,
    0x09B64C2Bu, 0x7EB17CBDu, 0xE7B82D07u, 0x90BF1D91u, 0x1DB71064u, 0x6AB020F2u,
    0xF3B97148u, 0x84BE41DEu, 0x1ADAD47Du, 0x6DDDE4EBu, 0xF4D4B551u, 0x83D385C7u,
    0x136C9856u, 0x646BA8C0u, 0xFD62F97Au, 0x8A65C9ECu, 0x14015C4Fu, 0x63066CD9u,
    0xFA0F3D63u, 0x8D080DF5u, 0x3B6E20C8u, 0x4C69105Eu, 0xD56041E4u, 0xA2677172u,
    0x3C03E4D1u, 0x4B04D447u, 0xD20D85FDu, 0xA50AB56Bu, 0x35B5A8FAu, 0x42B2986Cu,
    0xDBBBC9D6u, 0xACBCF940u, 0x32D86CE3u, 0x45DF5C75u, 0xDCD60DCFu, 0xABD13D59u,
    0x26D930ACu, 0x51DE003Au, 0xC8D75180u, 0xBFD06116u, 0x21B4F4B5u, 0x56B3C423u,
    0xCFBA9599u, 0xB8BDA50Fu, 0x2802B89Eu, 0x5F058808u, 0xC60CD9B2u, 0xB10BE924u,
    0x2F6F7C87u, 0x58684C11u, 0xC1611DABu, 0xB6662D3Du, 0x76DC4190u, 0x01DB7106u,
    0x98D220BCu, 0xEFD5102Au, 0x71B18589u, 0x06B6B51Fu, 0x9FBFE4A5u, 0xE8B8D433u,
    0x7807C9A2u, 0x0F00F934u, 0x9609A88Eu, 0xE10E9818u, 0x7F6A0DBBu, 0x086D3D2Du,
    0x91646C97u, 0xE6635C01u, 0x6B6B51F4u, 0x1C6C6162u, 0x856530D8u, 0xF262004Eu,
    0x6C0695EDu, 0x1B01A57Bu, 0x8208F4C1u, 0xF50FC457u, 0x65B0D9C6u, 0x12B7E950u,
    0x8BBEB8EAu, 0xFCB9887Cu, 0x62DD1DDFu, 0x15DA2D49u, 0x8CD37CF3u, 0xFBD44C65u,
    0x4DB26158u, 0x3AB551CEu, 0xA3BC0074u, 0xD4BB30E2u, 0x4ADFA541u, 0x3DD895D7u,
    0xA4D1C46Du, 0xD3D6F4FBu, 0x4369E96Au, 0x346ED9FCu, 0xAD678846u, 0xDA60B8D0u,
    0x44042D73u, 0x33031DE5u, 0xAA0A4C5Fu, 0xDD0D7CC9u, 0x5005713Cu, 0x270241AAu,
    0xBE0B1010u, 0xC90C2086u, 0x5768B525u, 0x206F85B3u, 0xB966D409u, 0xCE61E49Fu,
    0x5EDEF90Eu, 0x29D9C998u, 0xB0D09822u, 0xC7D7A8B4u, 0x59B33D17u, 0x2EB40D81u,
    0xB7BD5C3Bu, 0xC0BA6CADu, 0xEDB88320u, 0x9ABFB3B6u, 0x03B6E20Cu, 0x74B1D29Au,
    0xEAD54739u, 0x9DD277AFu, 0x04DB2615u, 0x73DC1683u, 0xE3630B12u, 0x94643B84u,
    0x0D6D6A3Eu, 0x7A6A5AA8u, 0xE40ECF0Bu, 0x9309FF9Du, 0x0A00AE27u, 0x7D079EB1u,
    0xF00F9344u, 0x8708A3D2u, 0x1E01F268u, 0x6906C2FEu, 0xF762575Du, 0x806567CBu,
    0x196C3671u, 0x6E6B06E7u, 0xFED41B76u, 0x89D32BE0u, 0x10DA7A5Au, 0x67DD4ACCu,
    0xF9B9DF6Fu, 0x8EBEEFF9u, 0x17B7BE43u, 0x60B08ED5u, 0xD6D6A3E8u, 0xA1D1937Eu,
    0x38D8C2C4u, 0x4FDFF252u, 0xD1BB67F1u, 0xA6BC5767u, 0x3FB506DDu, 0x48B2364Bu,
    0xD80D2BDAu, 0xAF0A1B4Cu, 0x36034AF6u, 0x41047A60u, 0xDF60EFC3u, 0xA867DF55u,
    0x316E8EEFu, 0x4669BE79u, 0xCB61B38Cu, 0xBC66831Au, 0x256FD2A0u, 0x5268E236u,
    0xCC0C7795u, 0xBB0B4703u, 0x220216B9u, 0x5505262Fu, 0xC5BA3BBEu, 0xB2BD0B28u,
    0x2BB45A92u, 0x5CB36A04u, 0xC2D7FFA7u, 0xB5D0CF31u, 0x2CD99E8Bu, 0x5BDEAE1Du,
    0x9B64C2B0u, 0xEC63F226u, 0x756AA39Cu, 0x026D930Au, 0x9C0906A9u, 0xEB0E363Fu,
    0x72076785u, 0x05005713u, 0x95BF4A82u, 0xE2B87A14u, 0x7BB12BAEu, 0x0CB61B38u,
    0x92D28E9Bu, 0xE5D5BE0Du, 0x7CDCEFB7u, 0x0BDBDF21u, 0x86D3D2D4u, 0xF1D4E242u,
    0x68DDB3F8u, 0x1FDA836Eu, 0x81BE16CDu, 0xF6B9265Bu, 0x6FB077E1u, 0x18B74777u,
    0x88085AE6u, 0xFF0F6A70u, 0x66063BCAu, 0x11010B5Cu, 0x8F659EFFu, 0xF862AE69u,
    0x616BFFD3u, 0x166CCF45u, 0xA00AE278u, 0xD70DD2EEu, 0x4E048354u, 0x3903B3C2u,
    0xA7672661u, 0xD06016F7u, 0x4969474Du, 0x3E6E77DBu, 0xAED16A4Au, 0xD9D65ADCu,
    0x40DF0B66u, 0x37D83BF0u, 0xA9BCAE53u, 0xDEBB9EC5u, 0x47B2CF7Fu, 0x30B5FFE9u,
    0xBDBDF21Cu, 0xCABAC28Au, 0x53B39330u, 0x24B4A3A6u, 0xBAD03605u, 0xCDD70693u,
    0x54DE5729u, 0x23D967BFu, 0xB3667A2Eu, 0xC4614AB8u, 0x5D681B02u, 0x2A6F2B94u,
    0xB40BBE37u, 0xC30C8EA1u, 0x5A05DF1Bu, 0x2D02EF8Du
};

uint32_t parc_crc32(const uint8_t *data, size_t size)
{
    uint32_t r = 0xFFFFFFFFu;
    for (size_t i = 0; i < size; i++) {
        r = (r >> 8) ^ crc_table[(r ^ data[i]) & 0xFFu];
    }
    return r ^ 0xFFFFFFFFu;
}

/* --- little-endian fields (E3), byte by byte: no struct is laid over the wire ------------------ */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

static void put_u64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) {
        p[i] = (uint8_t)(v >> (8 * i));
    }
}

/* f64: the IEEE 754 bits of the double, little-endian; any NaN as the quiet NaN 0x7FF8000000000000 */
static void put_f64(uint8_t *p, double v)
{
    uint64_t bits = 0x7FF8000000000000u;
    if (v == v) {
        memcpy(&bits, &v, sizeof bits);
    }
    put_u64(p, bits);
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const uint8_t *p)
{
    return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}

/* i32, two's complement, without relying on the conversion of an out-of-range unsigned value */
static int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    return u <= 0x7FFFFFFFu ? (int32_t)u : -(int32_t)(~u) - 1;
}

static double get_f64(const uint8_t *p)
{
    uint64_t bits = get_u64(p);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

/* --- sizes and sides ------------------------------------------------------------------------ */

/* F6: HELLO 48, WELCOME 88, REFUSE 88, START 20, SAMPLE 96, COMMAND 44, BYE 24, STATS 60 */
static const uint8_t type_size[9] = {0, 48, 88, 88, 20, 96, 44, 24, 60};

size_t parc_size_of(uint8_t type)
{
    return (type >= 1 && type <= 8) ? type_size[type] : 0;
}

/* F9: the types each side receives */
static int side_receives(parc_side side, uint8_t type)
{
    switch (side) {
    case PARC_TARGET_SIDE:
        return type == PARC_HELLO || type == PARC_START || type == PARC_COMMAND || type == PARC_BYE;
    case PARC_BRIDGE_SIDE:
        return type == PARC_WELCOME || type == PARC_REFUSE || type == PARC_SAMPLE || type == PARC_STATS ||
               type == PARC_BYE;
    default:
        return 1;
    }
}

/* --- payloads: one function per type and direction, offsets from the document's tables --------- */

static void encode_sample(const parc_sample *s, uint8_t *b)
{
    put_u32(b + 16, s->index);
    put_u64(b + 20, s->target_time_ns);
    put_f64(b + 28, s->pressure_a_pa);
    put_f64(b + 36, s->pressure_b_pa);
    put_f64(b + 44, s->supply_pressure_pa);
    put_f64(b + 52, s->position_m);
    put_f64(b + 60, s->velocity_m_per_s);
    put_u32(b + 68, s->status);
    put_u32(b + 72, (uint32_t)s->applied_index);
    put_f64(b + 76, s->applied_valve_a_v);
    put_f64(b + 84, s->applied_valve_b_v);
}

static void decode_sample(const uint8_t *b, parc_sample *s)
{
    s->index = get_u32(b + 16);
    s->target_time_ns = get_u64(b + 20);
    s->pressure_a_pa = get_f64(b + 28);
    s->pressure_b_pa = get_f64(b + 36);
    s->supply_pressure_pa = get_f64(b + 44);
    s->position_m = get_f64(b + 52);
    s->velocity_m_per_s = get_f64(b + 60);
    s->status = get_u32(b + 68);
    s->applied_index = get_i32(b + 72);
    s->applied_valve_a_v = get_f64(b + 76);
    s->applied_valve_b_v = get_f64(b + 84);
}

static void encode_payload(const parc_msg *m, uint8_t *b)
{
    switch (m->type) {
    case PARC_HELLO:
        b[16] = m->u.hello.mode;
        put_u32(b + 20, m->u.hello.period_ns);
        put_u32(b + 24, m->u.hello.watchdog_ms);
        put_f64(b + 28, m->u.hello.safe_voltage_a_v);
        put_f64(b + 36, m->u.hello.safe_voltage_b_v);
        break;
    case PARC_WELCOME:
        put_u32(b + 16, m->u.welcome.period_ns);
        put_u32(b + 20, m->u.welcome.watchdog_ms);
        put_u32(b + 24, m->u.welcome.periods);
        put_f64(b + 28, m->u.welcome.min_voltage_v);
        put_f64(b + 36, m->u.welcome.max_voltage_v);
        put_f64(b + 44, m->u.welcome.max_pressure_pa);
        memcpy(b + 52, m->u.welcome.identity, PARC_IDENTITY_SIZE);
        break;
    case PARC_REFUSE:
        b[16] = m->u.refuse.reason;
        put_u16(b + 18, m->u.refuse.target_version);
        memcpy(b + 20, m->u.refuse.text, PARC_TEXT_SIZE);
        break;
    case PARC_SAMPLE:
        encode_sample(&m->u.sample, b);
        break;
    case PARC_COMMAND:
        put_u32(b + 16, m->u.command.answers);
        put_f64(b + 20, m->u.command.valve_a_v);
        put_f64(b + 28, m->u.command.valve_b_v);
        b[36] = m->u.command.flags;
        break;
    case PARC_BYE:
        b[16] = m->u.bye.reason;
        break;
    case PARC_STATS: {
        const parc_stats *s = &m->u.stats;
        const uint32_t fields[10] = {s->periods, s->commands_applied, s->missed_periods, s->safe_state_periods,
                                     s->watchdog_trips, s->bad_datagrams, s->stale_commands, s->overruns,
                                     s->latency_p50_us, s->latency_p99_us};
        for (int i = 0; i < 10; i++) {
            put_u32(b + 16 + 4 * i, fields[i]);
        }
        break;
    }
    default:
        break;
    }
}

static void decode_payload(const uint8_t *b, parc_msg *m)
{
    switch (m->type) {
    case PARC_HELLO:
        m->u.hello.mode = b[16];
        m->u.hello.period_ns = get_u32(b + 20);
        m->u.hello.watchdog_ms = get_u32(b + 24);
        m->u.hello.safe_voltage_a_v = get_f64(b + 28);
        m->u.hello.safe_voltage_b_v = get_f64(b + 36);
        break;
    case PARC_WELCOME:
        m->u.welcome.period_ns = get_u32(b + 16);
        m->u.welcome.watchdog_ms = get_u32(b + 20);
        m->u.welcome.periods = get_u32(b + 24);
        m->u.welcome.min_voltage_v = get_f64(b + 28);
        m->u.welcome.max_voltage_v = get_f64(b + 36);
        m->u.welcome.max_pressure_pa = get_f64(b + 44);
        memcpy(m->u.welcome.identity, b + 52, PARC_IDENTITY_SIZE);
        break;
    case PARC_REFUSE:
        m->u.refuse.reason = b[16];
        m->u.refuse.target_version = get_u16(b + 18);
        memcpy(m->u.refuse.text, b + 20, PARC_TEXT_SIZE);
        break;
    case PARC_SAMPLE:
        decode_sample(b, &m->u.sample);
        break;
    case PARC_COMMAND:
        m->u.command.answers = get_u32(b + 16);
        m->u.command.valve_a_v = get_f64(b + 20);
        m->u.command.valve_b_v = get_f64(b + 28);
        m->u.command.flags = b[36];
        break;
    case PARC_BYE:
        m->u.bye.reason = b[16];
        break;
    case PARC_STATS: {
        uint32_t f[10];
        for (int i = 0; i < 10; i++) {
            f[i] = get_u32(b + 16 + 4 * i);
        }
        parc_stats s = {f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9]};
        m->u.stats = s;
        break;
    }
    default:
        break;
    }
}

/* F8: every code one this version defines */
static int codes_defined(const parc_msg *m)
{
    switch (m->type) {
    case PARC_HELLO:
        return m->u.hello.mode <= PARC_MODE_LOCKSTEP;
    case PARC_REFUSE:
        return m->u.refuse.reason >= PARC_REFUSE_VERSION && m->u.refuse.reason <= PARC_REFUSE_SAFE_VOLTAGE;
    case PARC_BYE:
        return m->u.bye.reason <= PARC_BYE_ERROR;
    case PARC_COMMAND:
        return (m->u.command.flags & ~PARC_COMMAND_SAFE) == 0;
    default:
        return 1;
    }
}

/* --- the receiver's checks, in the document's order: the first that fails decides -------------- */

parc_check parc_decode(const uint8_t *data, size_t size, parc_side receiver, parc_msg *out)
{
    if (size < PARC_HEADER_SIZE + PARC_CRC_SIZE) {
        return PARC_F1_SHORT;
    }
    if (data[0] != 'P' || data[1] != 'A' || data[2] != 'R' || data[3] != 'C') {
        return PARC_F2_MAGIC;
    }
    if (parc_crc32(data, size - PARC_CRC_SIZE) != get_u32(data + size - PARC_CRC_SIZE)) {
        return PARC_F3_CRC;
    }
    memset(out, 0, sizeof *out);
    out->version = get_u16(data + 4);
    out->type = data[6];
    out->flags = data[7];
    out->sequence = get_u32(data + 8);
    if (out->version != PARC_VERSION) {
        return PARC_F4_VERSION;
    }
    if (parc_size_of(out->type) == 0) {
        return PARC_F5_TYPE;
    }
    if (size != parc_size_of(out->type)) {
        return PARC_F6_SIZE;
    }
    if (out->flags != 0) {
        return PARC_F7_FLAGS;
    }
    out->session = get_u32(data + 12);
    decode_payload(data, out);
    if (!codes_defined(out)) {
        return PARC_F8_CODE;
    }
    if (!side_receives(receiver, out->type)) {
        return PARC_F9_SIDE;
    }
    return PARC_OK;
}

size_t parc_encode(const parc_msg *msg, uint8_t *out, size_t capacity)
{
    size_t size = parc_size_of(msg->type);
    if (size == 0 || capacity < size) {
        return 0;
    }
    memset(out, 0, size);   /* E4: padding is 0 */
    out[0] = 'P';
    out[1] = 'A';
    out[2] = 'R';
    out[3] = 'C';
    put_u16(out + 4, PARC_VERSION);
    out[6] = msg->type;
    out[7] = 0;
    put_u32(out + 8, msg->sequence);
    put_u32(out + 12, msg->session);
    encode_payload(msg, out);
    put_u32(out + size - PARC_CRC_SIZE, parc_crc32(out, size - PARC_CRC_SIZE));
    return size;
}

void parc_set_text(uint8_t *field, size_t field_size, const char *text)
{
    size_t n = 0;
    while (text[n] != '\0' && n < field_size) {
        n++;
    }
    if (text[n] != '\0') {
        /* cut before a continuation byte (10xxxxxx) so the field ends on a whole character */
        while (n > 0 && ((uint8_t)text[n] & 0xC0u) == 0x80u) {
            n--;
        }
    }
    memcpy(field, text, n);
    memset(field + n, 0, field_size - n);
}
