/* The serial link codec (format in link.h and docs/firmware.md). */
#include "link.h"

#include <math.h>
#include <string.h>

#include "law_gains.h"

#ifdef __AVR__
#define ROM_READ(dst, src, n) memcpy_P((dst), (src), (n))
#else
#define ROM_READ(dst, src, n) memcpy((dst), (src), (n))
#endif

/* CRC-16/CCITT-FALSE four bits at a time: a 16-entry table (32 bytes of flash) instead of eight shifts
 * per byte (measured on the chip: 72 instead of ~150 cycles per byte) */
static const uint16_t CRC_NIBBLE[16]
#ifdef __AVR__
    PROGMEM
#endif
    = {0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50a5, 0x60c6, 0x70e7,
       0x8108, 0x9129, 0xa14a, 0xb16b, 0xc18c, 0xd1ad, 0xe1ce, 0xf1ef};

static uint16_t crc_nibble(uint8_t i)
{
#ifdef __AVR__
    return pgm_read_word(&CRC_NIBBLE[i]);
#else
    return CRC_NIBBLE[i];
#endif
}

uint16_t link_crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc = (uint16_t)((crc << 4) ^ crc_nibble((uint8_t)((crc >> 12) ^ (data[i] >> 4))));
        crc = (uint16_t)((crc << 4) ^ crc_nibble((uint8_t)((crc >> 12) ^ (data[i] & 0x0Fu))));
    }
    return crc;
}

size_t link_cobs_encode(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

size_t link_cobs_decode(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t i = 0, o = 0;
    while (i < n) {
        uint8_t code = in[i++];
        if (code == 0 || i + (size_t)code - 1 > n)
            return 0;
        for (uint8_t k = 1; k < code; k++) {
            if (in[i] == 0)
                return 0;
            out[o++] = in[i++];
        }
        if (code != 0xFF && i < n)
            out[o++] = 0;
    }
    return o;
}

int link_payload_length(uint8_t type)
{
    switch (type) {
    case LINK_T_CONFIG: return LINK_LEN_CONFIG;
    case LINK_T_GAIN: return LINK_LEN_GAIN;
    case LINK_T_STATE: return LINK_LEN_STATE;
    case LINK_T_QUERY: return LINK_LEN_QUERY;
    case LINK_T_OUTPUT: return LINK_LEN_OUTPUT;
    case LINK_T_STATUS: return LINK_LEN_STATUS;
    default: return -1;
    }
}

/* little-endian field writers/readers (both the AVR and x86-64 are little-endian; memcpy keeps the
 * access unaligned-safe) */
#define PUT(p, v) do { memcpy((p), &(v), sizeof(v)); (p) += sizeof(v); } while (0)
#define GET(p, v) do { memcpy(&(v), (p), sizeof(v)); (p) += sizeof(v); } while (0)

static size_t pack(uint8_t type, const link_body_t *b, uint8_t *p0)
{
    uint8_t *p = p0;
    uint8_t z = 0;
    switch (type) {
    case LINK_T_CONFIG: {
        const link_config_t *c = &b->config;
        PUT(p, c->kind); PUT(p, c->variant); PUT(p, c->flags); PUT(p, c->n_neurons);
        PUT(p, c->period_us); PUT(p, c->timeout_periods); PUT(p, c->telemetry_every);
        PUT(p, c->b1); PUT(p, c->b2); PUT(p, c->width0); PUT(p, c->torque_full_scale_nm);
        PUT(p, c->counts_per_rev); PUT(p, c->reserved);
        PUT(p, c->wheel_radius_m); PUT(p, c->half_track_m);
        for (int i = 0; i < LINK_NG; i++) PUT(p, c->gains[i]);
        break;
    }
    case LINK_T_GAIN:
        PUT(p, b->gain.index); PUT(p, z); PUT(p, z); PUT(p, z); PUT(p, b->gain.value);
        break;
    case LINK_T_STATE: {
        const link_state_t *s = &b->state;
        PUT(p, s->t_ms);
        for (int i = 0; i < 5; i++) PUT(p, s->xm[i]);
        for (int i = 0; i < 9; i++) PUT(p, s->ref[i]);
        PUT(p, s->v_r); PUT(p, s->w_r); PUT(p, s->goal[0]); PUT(p, s->goal[1]);
        break;
    }
    case LINK_T_QUERY:
        break;
    case LINK_T_OUTPUT: {
        const link_output_t *o = &b->output;
        PUT(p, o->step); PUT(p, o->state_seq); PUT(p, o->status); PUT(p, o->age_periods);
        PUT(p, o->step_cycles); PUT(p, o->torque_nm[0]); PUT(p, o->torque_nm[1]);
        PUT(p, o->enc_counts[0]); PUT(p, o->enc_counts[1]);
        PUT(p, o->wheel_rad_s[0]); PUT(p, o->wheel_rad_s[1]);
        PUT(p, o->frames_ok); PUT(p, o->frames_bad);
        uint32_t pad = 0;
        PUT(p, pad);
        break;
    }
    case LINK_T_STATUS: {
        const link_status_t *s = &b->status;
        PUT(p, s->frames_ok);
        for (int i = 0; i < LINK_N_ERRORS; i++) PUT(p, s->bad[i]);
        PUT(p, s->overruns); PUT(p, s->timeouts); PUT(p, s->stack_peak_bytes); PUT(p, s->static_ram_bytes);
        PUT(p, s->reset_flags); PUT(p, s->configured); PUT(p, s->gains_applied);
        PUT(p, s->steps); PUT(p, s->step_cycles_max); PUT(p, s->f_cpu_hz); PUT(p, s->period_us);
        PUT(p, s->i2c_frames); PUT(p, s->i2c_errors); PUT(p, s->reserved);
        break;
    }
    default:
        return 0;
    }
    return (size_t)(p - p0);
}

static int finite_f(float x) { return isfinite(x); }

static enum link_error unpack(uint8_t type, const uint8_t *p, link_body_t *b)
{
    int bad = 0;
    switch (type) {
    case LINK_T_CONFIG: {
        link_config_t *c = &b->config;
        GET(p, c->kind); GET(p, c->variant); GET(p, c->flags); GET(p, c->n_neurons);
        GET(p, c->period_us); GET(p, c->timeout_periods); GET(p, c->telemetry_every);
        GET(p, c->b1); GET(p, c->b2); GET(p, c->width0); GET(p, c->torque_full_scale_nm);
        GET(p, c->counts_per_rev); GET(p, c->reserved);
        GET(p, c->wheel_radius_m); GET(p, c->half_track_m);
        for (int i = 0; i < LINK_NG; i++) GET(p, c->gains[i]);
        bad = !finite_f(c->b1) || !finite_f(c->b2) || !finite_f(c->width0) || !finite_f(c->torque_full_scale_nm)
              || !finite_f(c->wheel_radius_m) || !finite_f(c->half_track_m);
        for (int i = 0; i < LINK_NG; i++)
            if (!finite_f(c->gains[i]) && !(i == LAW_G_TLIM && isinf(c->gains[i]) && c->gains[i] > 0))
                bad = 1;
        break;
    }
    case LINK_T_GAIN:
        GET(p, b->gain.index); p += 3; GET(p, b->gain.value);
        bad = !finite_f(b->gain.value);
        break;
    case LINK_T_STATE: {
        link_state_t *s = &b->state;
        GET(p, s->t_ms);
        for (int i = 0; i < 5; i++) { GET(p, s->xm[i]); bad |= !finite_f(s->xm[i]); }
        for (int i = 0; i < 9; i++) { GET(p, s->ref[i]); bad |= !finite_f(s->ref[i]); }
        GET(p, s->v_r); GET(p, s->w_r); GET(p, s->goal[0]); GET(p, s->goal[1]);
        bad |= !finite_f(s->v_r) || !finite_f(s->w_r) || !finite_f(s->goal[0]) || !finite_f(s->goal[1]);
        break;
    }
    case LINK_T_QUERY:
        break;
    case LINK_T_OUTPUT: {
        link_output_t *o = &b->output;
        GET(p, o->step); GET(p, o->state_seq); GET(p, o->status); GET(p, o->age_periods);
        GET(p, o->step_cycles); GET(p, o->torque_nm[0]); GET(p, o->torque_nm[1]);
        GET(p, o->enc_counts[0]); GET(p, o->enc_counts[1]);
        GET(p, o->wheel_rad_s[0]); GET(p, o->wheel_rad_s[1]);
        GET(p, o->frames_ok); GET(p, o->frames_bad);
        break;
    }
    case LINK_T_STATUS: {
        link_status_t *s = &b->status;
        GET(p, s->frames_ok);
        for (int i = 0; i < LINK_N_ERRORS; i++) GET(p, s->bad[i]);
        GET(p, s->overruns); GET(p, s->timeouts); GET(p, s->stack_peak_bytes); GET(p, s->static_ram_bytes);
        GET(p, s->reset_flags); GET(p, s->configured); GET(p, s->gains_applied);
        GET(p, s->steps); GET(p, s->step_cycles_max); GET(p, s->f_cpu_hz); GET(p, s->period_us);
        GET(p, s->i2c_frames); GET(p, s->i2c_errors); GET(p, s->reserved);
        break;
    }
    default:
        return LINK_E_TYPE;
    }
    return bad ? LINK_E_NONFINITE : LINK_OK;
}

int link_block_length_ok(size_t n)
{
    static const uint8_t types[] = {LINK_T_CONFIG, LINK_T_GAIN, LINK_T_STATE, LINK_T_QUERY, LINK_T_OUTPUT, LINK_T_STATUS};
    for (uint8_t i = 0; i < sizeof(types); i++)
        if (n == (size_t)(link_payload_length(types[i]) + LINK_HEADER + LINK_CRC + 1))
            return 1;
    return 0;
}

/* link_encode and link_decode_inplace rely on every packet fitting one COBS run */
typedef char link_packet_fits_one_block[LINK_MAX_PACKET < 254 ? 1 : -1];

size_t link_encode(uint8_t type, uint8_t seq, const link_body_t *body, uint8_t *out)
{
    /* the packet is built where its COBS block goes, one byte on: a packet shorter than 254 bytes has no
     * code byte inside its block, so each byte is encoded where it lies (no packet copy on the stack) */
    uint8_t *pkt = out + 2;
    pkt[0] = LINK_VERSION;
    pkt[1] = type;
    pkt[2] = seq;
    size_t n = LINK_HEADER + pack(type, body, pkt + LINK_HEADER);
    uint16_t crc = link_crc16(pkt, n);
    pkt[n++] = (uint8_t)(crc & 0xFFu);
    pkt[n++] = (uint8_t)(crc >> 8);
    out[0] = 0;
    size_t m = 1 + link_cobs_encode(pkt, n, out + 1);
    out[m++] = 0;
    return m;
}

enum link_error link_parse(const uint8_t *pkt, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body)
{
    if (n < LINK_HEADER + LINK_CRC)
        return LINK_E_LENGTH;
    uint16_t crc = (uint16_t)(pkt[n - 2] | ((uint16_t)pkt[n - 1] << 8));
    if (link_crc16(pkt, n - LINK_CRC) != crc)
        return LINK_E_CRC;
    if (pkt[0] != LINK_VERSION)
        return LINK_E_VERSION;
    int len = link_payload_length(pkt[1]);
    if (len < 0)
        return LINK_E_TYPE;
    if ((size_t)len != n - LINK_HEADER - LINK_CRC)
        return LINK_E_LENGTH;
    *type = pkt[1];
    *seq = pkt[2];
    return unpack(pkt[1], pkt + LINK_HEADER, body);
}

enum link_error link_decode_inplace(uint8_t *block, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body)
{
    if (n > LINK_MAX_WIRE)
        return LINK_E_OVERFLOW;
    /* every packet is shorter than 254 bytes, so its COBS block is exactly one byte longer: a block of
     * any other length is refused before decoding (noise costs the board almost nothing) */
    if (!link_block_length_ok(n))
        return LINK_E_LENGTH;
    size_t m = link_cobs_decode(block, n, block);
    if (m == 0)
        return LINK_E_COBS;
    return link_parse(block, m, type, seq, body);
}

enum link_error link_decode(const uint8_t *block, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body)
{
    uint8_t pkt[LINK_MAX_WIRE];
    if (n > LINK_MAX_WIRE)
        return LINK_E_OVERFLOW;
    memcpy(pkt, block, n);
    return link_decode_inplace(pkt, n, type, seq, body);
}

/* the generated range table of a controller kind (law_gains.h, from the Python gain specification) */
static const law_gain_range *ranges_of(uint8_t kind, int *n)
{
    switch (kind) {
    case LAW_KIND_BHSMC: *n = LAW_N_RANGES_BHSMC; return LAW_RANGES_BHSMC;
    case LAW_KIND_ABHSMC: *n = LAW_N_RANGES_ABHSMC; return LAW_RANGES_ABHSMC;
    case LAW_KIND_SOSMC: *n = LAW_N_RANGES_RBFN_SOSMC; return LAW_RANGES_RBFN_SOSMC;
    default: *n = 0; return 0;
    }
}

static int range_holds(const law_gain_range *r, float x)
{
    if (!isfinite(x))
        return 0;
    if ((r->flags & LAW_RANGE_XMIN) ? !(x > r->minimum) : !(x >= r->minimum))
        return 0;
    if (!(r->flags & LAW_RANGE_NOMAX) && ((r->flags & LAW_RANGE_XMAX) ? !(x < r->maximum) : !(x <= r->maximum)))
        return 0;
    if ((r->flags & LAW_RANGE_INT) && x != floorf(x))
        return 0;
    return 1;
}

/* the range of gain-vector entry i of a kind; 0 if the gain is not one stored as itself */
static int find_range(uint8_t kind, int i, law_gain_range *out)
{
    int n;
    const law_gain_range *t = ranges_of(kind, &n);
    for (int k = 0; k < n; k++) {
        ROM_READ(out, &t[k], sizeof(*out));
        if (out->index == i)
            return 1;
    }
    return 0;
}

static int gains_hold(uint8_t kind, const float g[LINK_NG])
{
    /* one pass over the kind's range table (one entry per gain stored as itself): a lookup per gain
     * read the table from flash 40 times, some 7 ms at 16 MHz, which delayed the next control step */
    int n;
    const law_gain_range *t = ranges_of(kind, &n);
    law_gain_range r;
    for (int k = 0; k < n; k++) {
        ROM_READ(&r, &t[k], sizeof(r));
        if (r.index >= 0 && r.index < LINK_NG && !range_holds(&r, g[(int)r.index]))
            return 0;
    }
    /* entries derived from several gains, or fixed by the law: checked here */
    if (!(g[LAW_G_TLIM] > 0))
        return 0; /* +inf (none) or a positive limit [N m] */
    if (kind == LAW_KIND_SOSMC)
        for (int i = LAW_G_ST_K1_POS; i <= LAW_G_ST_K2_HEAD; i++)
            if (!(g[i] > 0))
                return 0; /* super-twisting gains from the Lipschitz bounds */
    if (kind != LAW_KIND_BHSMC) {
        if (g[LAW_G_INPUTS] == (float)LAW_INPUTS_PAPER) {
            if (g[LAW_G_N_INPUTS] != 6.0f)
                return 0;
        } else if (g[LAW_G_INPUTS] == (float)LAW_INPUTS_HEADING_VELOCITY) {
            if (g[LAW_G_N_INPUTS] != 4.0f)
                return 0;
        } else {
            return 0;
        }
        if (!(g[LAW_G_B_MIN] <= g[LAW_G_B_MAX]))
            return 0;
    }
    if (kind == LAW_KIND_ABHSMC && g[LAW_G_ADAPT] != (float)LAW_ADAPT_PAPER && g[LAW_G_ADAPT] != (float)LAW_ADAPT_LUMPED)
        return 0; /* the adaptation: a choice, not a range */
    return 1;
}

enum link_error link_check_config(const link_config_t *c, uint8_t max_neurons)
{
    if (c->kind > LAW_KIND_SOSMC || c->variant > LAW_VARIANT_CORRECTED)
        return LINK_E_RANGE;
    if (c->period_us < 1000u || c->period_us > 32000u || c->timeout_periods == 0)
        return LINK_E_RANGE;
    if (!(c->b1 > 0) || !(c->b2 > 0) || !(c->torque_full_scale_nm > 0) || !(c->wheel_radius_m > 0)
        || !(c->half_track_m > 0) || c->counts_per_rev == 0)
        return LINK_E_RANGE;
    if (!gains_hold(c->kind, c->gains))
        return LINK_E_RANGE;
    if (c->kind != LAW_KIND_BHSMC) {
        if (c->n_neurons < 1 || c->n_neurons > max_neurons || (float)c->n_neurons != c->gains[LAW_G_N_NEURONS])
            return LINK_E_RANGE;
        if (!(c->width0 >= c->gains[LAW_G_B_MIN] && c->width0 <= c->gains[LAW_G_B_MAX]))
            return LINK_E_RANGE;
    } else if (c->n_neurons != 0) {
        return LINK_E_RANGE;
    }
    return LINK_OK;
}

enum link_error link_check_gain(uint8_t kind, const float gains[LINK_NG], const link_gain_t *g)
{
    law_gain_range r;
    /* only gains stored as themselves may change one by one; the neuron count needs a new CONFIG */
    if (g->index >= LINK_NG || g->index == LAW_G_N_NEURONS || !find_range(kind, g->index, &r))
        return LINK_E_RANGE;
    if (!range_holds(&r, g->value))
        return LINK_E_RANGE;
    float trial[LINK_NG];
    memcpy(trial, gains, sizeof(trial));
    trial[g->index] = g->value;
    return gains_hold(kind, trial) ? LINK_OK : LINK_E_RANGE;
}

int link_rx_byte(link_rx_t *rx, uint8_t byte, uint16_t *n)
{
    if (byte == 0) {
        int done = rx->len > 0 && !rx->overflow;
        int was_overflow = rx->overflow;
        *n = rx->len;
        rx->len = 0;
        rx->overflow = 0;
        return done ? 1 : (was_overflow ? -1 : 0);
    }
    if (rx->len >= sizeof(rx->buf)) {
        rx->overflow = 1;
        return 0;
    }
    rx->buf[rx->len++] = byte;
    return 0;
}
