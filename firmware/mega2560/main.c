/* ABHSMC firmware for the Arduino Mega 2560 R3 (ATmega2560, 16 MHz).
 *
 * Timer 1 sets the control period.  Each period: read the wheel encoders (interrupt counters), take the
 * newest valid STATE frame from the navigation computer, run the tracking law (firmware/law), write
 * PWM and direction to the two H-bridges, answer an OUTPUT frame (torques, status, counters), and every
 * telemetry_every periods write the telemetry frames to the ESP32 over I2C.  No valid STATE frame
 * within timeout_periods: brake and report it.  A bad frame of any kind is counted and dropped; it
 * never changes the torques.  Pins and wiring: docs/firmware.md.
 *
 *   UART0 (USB, D0/D1) 1 Mbaud 8N1: the serial link (link.h)
 *   D6  OC4A  right PWM    D22 PA0 right IN1   D23 PA1 right IN2      (20 kHz fast PWM)
 *   D7  OC4B  left PWM     D24 PA2 left IN3    D25 PA3 left IN4
 *   D2  INT4  right encoder A   D3  INT5 right encoder B             (x4 quadrature)
 *   D19 INT2  left encoder A    D18 INT3 left encoder B
 *   D20/D21   I2C SDA/SCL to the ESP32 (address ABHSMC_I2C_ADDRESS), 400 kHz
 *   D13 PB7   high while a control step runs (the on-board LED; a scope or the simulator times it)
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <math.h>
#include <string.h>
#include <util/atomic.h>

#include "../common/abhsmc_i2c_frame.h"
#include "../law/law.h"
#include "link.h"

#ifndef F_CPU
#define F_CPU 16000000UL
#endif
#ifndef LINK_BAUD
#define LINK_BAUD 1000000UL
#endif
#define TIMER1_PRESCALE 8u
#define PWM_TOP 799u /* 16 MHz / (1 + 799) = 20 kHz */
#define I2C_HZ 400000UL

/* ---- memory: the stack is painted at reset, its low-water mark read on a QUERY ------------------ */
#define PAINT 0xC5u
extern uint8_t _end;
extern uint8_t __stack;
void paint_stack(void) __attribute__((naked, used, section(".init1")));
void paint_stack(void)
{
    __asm volatile("    ldi r30, lo8(_end)\n"
                   "    ldi r31, hi8(_end)\n"
                   "    ldi r24, lo8(0xC5)\n"
                   "    ldi r25, hi8(__stack)\n"
                   "1:  st Z+, r24\n"
                   "    cpi r30, lo8(__stack)\n"
                   "    cpc r31, r25\n"
                   "    brlo 1b\n"
                   "    breq 1b\n" ::);
}

static uint16_t stack_peak_bytes(void)
{
    const uint8_t *p = &_end;
    while (p <= &__stack && *p == PAINT)
        p++;
    return (uint16_t)(&__stack - p + 1);
}

/* ---- serial: the receive interrupt cuts COBS blocks; the main loop checks them ---------------------- */
/* The interrupt writes each block straight into one of two slots and hands over those of a frame's
 * length; noise (blocks of no frame's length, too long, or with no free slot) is counted right there.
 * No call, so the common path (a byte inside a block) costs some 30 cycles: a flood at full baud
 * leaves the control step most of the chip. */
#define RX_SLOTS 2u
/* the receive interrupt counts a block's bytes in a uint8_t: the longest frame must fit */
typedef char rx_block_fits_u8[LINK_MAX_WIRE <= 255 ? 1 : -1];
#define BLOCK(len) ((len) + LINK_HEADER + LINK_CRC + 1)
static uint8_t slot_buf[RX_SLOTS][LINK_MAX_WIRE];
static volatile uint8_t slot_len[RX_SLOTS]; /* 0: free */
static volatile uint8_t slot_seq[RX_SLOTS]; /* order of arrival */
static uint8_t rx_cur, rx_n, rx_over, rx_seq;
static uint8_t *rx_dst = slot_buf[0]; /* 0: both slots wait, the block is counted and dropped */
static volatile uint16_t rx_bad_length, rx_overflow;

ISR(USART0_RX_vect)
{
    uint8_t st = UCSR0A; /* framing error or data overrun: the flags belong to the byte in UDR0 */
    uint8_t b = UDR0;
    uint8_t n = rx_n;
    if (st & ((1 << FE0) | (1 << DOR0)))
        rx_over = 1; /* a byte is lost or broken: the block is counted and dropped at its delimiter */
    if (b) {
        if (n < LINK_MAX_WIRE) {
            if (rx_dst)
                rx_dst[n] = b;
            rx_n = (uint8_t)(n + 1u);
        } else {
            rx_over = 1;
        }
        return;
    }
    rx_n = 0;
    if (n == 0) {
        /* an empty block: a broken byte here (a line held low reads as 0x00) is counted, and the next
         * block is judged on its own (its length and CRC catch what the broken byte took from it) */
        if (rx_over) {
            rx_over = 0;
            rx_overflow++;
        }
        rx_dst = slot_len[rx_cur] ? 0 : slot_buf[rx_cur]; /* a slot may have come free */
        return;
    }
    if (rx_over) {
        rx_over = 0;
        rx_overflow++;
    } else if (n != BLOCK(LINK_LEN_STATE) && n != BLOCK(LINK_LEN_QUERY) && n != BLOCK(LINK_LEN_GAIN)
               && n != BLOCK(LINK_LEN_CONFIG) && n != BLOCK(LINK_LEN_OUTPUT) && n != BLOCK(LINK_LEN_STATUS)) {
        rx_bad_length++;
    } else if (!rx_dst) {
        rx_overflow++; /* both slots were taken when this block came: dropped and counted */
    } else {
        slot_len[rx_cur] = n;
        slot_seq[rx_cur] = rx_seq++;
        rx_cur = (uint8_t)(rx_cur ^ 1u);
    }
    rx_dst = slot_len[rx_cur] ? 0 : slot_buf[rx_cur];
}

#define TX_SIZE 256u
static uint8_t tx_ring[TX_SIZE];
static volatile uint8_t tx_head, tx_tail; /* TX_SIZE = 256: the indices wrap by themselves */
static uint16_t tx_dropped;

ISR(USART0_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~(1 << UDRIE0);
        return;
    }
    UDR0 = tx_ring[tx_tail++];
}

static void send_frame(uint8_t type, uint8_t seq, const link_body_t *body)
{
    uint8_t wire[LINK_MAX_ENCODED];
    size_t n = link_encode(type, seq, body, wire);
    uint8_t used = (uint8_t)(tx_head - tx_tail);
    if ((size_t)(TX_SIZE - 1u - used) < n) {
        tx_dropped++; /* the host does not read fast enough: drop the whole frame, never a part */
        return;
    }
    for (size_t i = 0; i < n; i++)
        tx_ring[(uint8_t)(tx_head + i)] = wire[i];
    tx_head = (uint8_t)(tx_head + n);
    UCSR0B |= (1 << UDRIE0);
}

/* ---- encoders: x4 quadrature on INT2..INT5 --------------------------------------------------------- */
static volatile int32_t enc[2]; /* [right, left] */
static uint8_t enc_prev[2];
/* index (prev AB << 2 | new AB) -> step: +1, -1, 0 (no move, or an impossible double step) */
static const int8_t QDEC[16] = {0, 1, -1, 0, -1, 0, 0, 1, 1, 0, 0, -1, 0, -1, 1, 0};

static inline uint8_t right_ab(void) { return (uint8_t)((PINE >> 4) & 3u); }                     /* PE4 A, PE5 B */
static inline uint8_t left_ab(void) { return (uint8_t)(((PIND >> 2) & 1u) | (((PIND >> 3) & 1u) << 1)); } /* PD2, PD3 */

static inline void enc_update(uint8_t w, uint8_t ab)
{
    enc[w] += QDEC[(enc_prev[w] << 2) | ab];
    enc_prev[w] = ab;
}
ISR(INT4_vect) { enc_update(0, right_ab()); }
ISR(INT5_vect, ISR_ALIASOF(INT4_vect));
ISR(INT2_vect) { enc_update(1, left_ab()); }
ISR(INT3_vect, ISR_ALIASOF(INT2_vect));

/* ---- H-bridges --------------------------------------------------------------------------------------- */
static void bridges_write(float t_right, float t_left, float full_scale, uint8_t brake)
{
    if (brake) {
        /* both inputs high with the enable on: the bridge shorts the motor (fast stop) */
        PORTA |= 0x0Fu;
        OCR4A = PWM_TOP + 1u;
        OCR4B = PWM_TOP + 1u;
        return;
    }
    float t[2] = {t_right, t_left};
    uint16_t duty[2];
    uint8_t dir = 0;
    for (uint8_t i = 0; i < 2; i++) {
        float d = fabsf(t[i]) / full_scale;
        if (d > 1.0f)
            d = 1.0f;
        duty[i] = (uint16_t)(d * (float)(PWM_TOP + 1u) + 0.5f);
        dir |= (uint8_t)((t[i] >= 0.0f ? 1u : 2u) << (2u * i)); /* IN1 forward, IN2 reverse */
    }
    PORTA = (uint8_t)((PORTA & 0xF0u) | dir);
    OCR4A = duty[0];
    OCR4B = duty[1];
}

/* ---- I2C master: the telemetry frames to the ESP32, interrupt-driven --------------------------------- */
#define TW_START 0x08
#define TW_REP_START 0x10
#define TW_MT_SLA_ACK 0x18
#define TW_MT_DATA_ACK 0x28
static uint8_t i2c_buf[3][ABHSMC_FRAME_BYTES];
static volatile uint8_t i2c_frames_left, i2c_frame, i2c_pos;
static volatile uint8_t i2c_busy;
static volatile uint32_t i2c_sent;
static volatile uint16_t i2c_failed;

static void i2c_start(void) { TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN) | (1 << TWIE); }

ISR(TWI_vect)
{
    uint8_t st = TWSR & 0xF8u;
    if (st == TW_START || st == TW_REP_START) {
        TWDR = (uint8_t)(ABHSMC_I2C_ADDRESS << 1); /* SLA+W */
        i2c_pos = 0;
        TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWIE);
        return;
    }
    if ((st == TW_MT_SLA_ACK || st == TW_MT_DATA_ACK) && i2c_pos < ABHSMC_FRAME_BYTES) {
        TWDR = i2c_buf[i2c_frame][i2c_pos++];
        TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWIE);
        return;
    }
    if (st == TW_MT_DATA_ACK)
        i2c_sent++;
    else
        i2c_failed++; /* NACK or a bus error: this frame is lost, the next ones still go */
    if (--i2c_frames_left) {
        i2c_frame++;
        TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWSTO) | (1 << TWEN) | (1 << TWIE); /* stop, start */
    } else {
        TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN);
        i2c_busy = 0;
    }
}

/* ---- the control period ------------------------------------------------------------------------------- */
static volatile uint32_t ticks;
static volatile uint8_t tick_pending; /* a tick came that no step has served yet */
static volatile uint8_t in_step;
static volatile uint16_t overruns;

ISR(TIMER1_COMPA_vect)
{
    ticks++;
    tick_pending = 1;
    if (in_step)
        overruns++;
}

/* the settings of the last CONFIG (its gain vector is kept in gains, not twice) */
static struct {
    uint8_t kind, variant, flags, n_neurons;
    uint32_t period_us;
    uint16_t timeout_periods, telemetry_every, counts_per_rev;
    float b1, b2, width0, torque_full_scale_nm, wheel_radius_m, half_track_m;
} cfg;
/* one frame body for the main loop: the frame being decoded, then the answers it and the step send (never
 * two at once, and off the stack, whose peak is the step's) */
static link_body_t io_body;
static uint8_t configured;
static law_state law;
static float gains[LINK_NG];
static link_state_t last_state;
static uint8_t last_seq, have_state;
static uint32_t state_tick; /* the period (ticks count) in which the newest valid STATE came */
static uint32_t loop_tick;  /* the period the main loop is in (a tick during a decode still counts as before) */
static uint32_t frames_ok;
static uint16_t bad[LINK_N_ERRORS];
static uint16_t timeouts, gains_applied;
static uint8_t timed_out, reset_flags;
static uint32_t steps, step_cycles_max, t_ms, t_frac_us;
static uint32_t load_cycles_max_interval;
static int32_t enc_last[2];
/* when the counters were last read: the period (ticks) and the timer count in it (a new period starts
 * them again: set_period); the speeds of the last step */
static uint32_t enc_tick_last;
static uint16_t enc_tcnt_last;
static float w_last[2];
static uint16_t telemetry_count, telemetry_seq;

static void set_period(uint32_t period_us)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        OCR1A = (uint16_t)(period_us * (F_CPU / 1000000UL) / TIMER1_PRESCALE - 1u);
        TCNT1 = 0;
        TIFR1 = (1 << OCF1A);
        /* the counts from here on are timed in the new period: the next step's span starts now */
        enc_last[0] = enc[0];
        enc_last[1] = enc[1];
        enc_tick_last = ticks;
        enc_tcnt_last = 0;
    }
}

static void count_bad(enum link_error e)
{
    if (bad[e] != 0xFFFFu)
        bad[e]++;
}

static uint32_t frames_bad_total(void)
{
    uint32_t s = 0;
    for (uint8_t i = 1; i < LINK_N_ERRORS; i++)
        s += bad[i];
    return s;
}

static void send_status(uint8_t seq)
{
    memset(&io_body, 0, sizeof(io_body));
    link_status_t *s = &io_body.status;
    s->frames_ok = frames_ok;
    memcpy(s->bad, bad, sizeof(bad));
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { s->overruns = overruns; s->i2c_frames = i2c_sent; s->i2c_errors = i2c_failed; }
    s->timeouts = timeouts;
    s->stack_peak_bytes = stack_peak_bytes();
    s->static_ram_bytes = (uint16_t)((uint16_t)&_end - RAMSTART);
    s->reset_flags = reset_flags;
    s->configured = configured;
    s->gains_applied = gains_applied;
    s->steps = steps;
    s->step_cycles_max = step_cycles_max;
    s->f_cpu_hz = F_CPU;
    s->period_us = cfg.period_us;
    send_frame(LINK_T_STATUS, seq, &io_body);
}

static void keep_config(const link_config_t *c)
{
    cfg.kind = c->kind;
    cfg.variant = c->variant;
    cfg.flags = c->flags;
    cfg.n_neurons = c->n_neurons;
    cfg.period_us = c->period_us;
    cfg.timeout_periods = c->timeout_periods;
    cfg.telemetry_every = c->telemetry_every;
    cfg.counts_per_rev = c->counts_per_rev;
    cfg.b1 = c->b1;
    cfg.b2 = c->b2;
    cfg.width0 = c->width0;
    cfg.torque_full_scale_nm = c->torque_full_scale_nm;
    cfg.wheel_radius_m = c->wheel_radius_m;
    cfg.half_track_m = c->half_track_m;
}

static void handle_block(uint8_t *block, uint16_t n)
{
    link_body_t *body = &io_body;
    uint8_t type, seq;
    enum link_error e = link_decode_inplace(block, n, &type, &seq, body); /* the slot is free after this */
    if (e == LINK_OK) {
        switch (type) {
        case LINK_T_CONFIG:
            e = link_check_config(&body->config, LAW_M_CAP);
            if (e == LINK_OK) {
                if (law_init(&law, body->config.kind, body->config.gains, body->config.width0) != LAW_OK) {
                    e = LINK_E_RANGE;
                    break;
                }
                keep_config(&body->config);
                memcpy(gains, body->config.gains, sizeof(gains));
                configured = 1;
                have_state = 0;
                timed_out = 0;
                set_period(cfg.period_us);
            }
            break;
        case LINK_T_GAIN:
            e = configured ? link_check_gain(cfg.kind, gains, &body->gain) : LINK_E_RANGE;
            if (e == LINK_OK) {
                gains[body->gain.index] = body->gain.value;
                gains_applied++;
            }
            break;
        case LINK_T_STATE:
            last_state = body->state;
            last_seq = seq;
            have_state = 1;
            state_tick = loop_tick;
            break;
        case LINK_T_QUERY:
            send_status(seq);
            break;
        default:
            e = LINK_E_TYPE; /* a board-to-host type sent to the board */
        }
    }
    if (e == LINK_OK)
        frames_ok++;
    else
        count_bad(e);
}

/* One telemetry sample to the ESP32: motion, errors and status frames; ``xm`` NULL (a braked step that
 * ran no law: no fresh STATE, so no measured state to report) sends the status frame alone, and the
 * sample is posted without motion and error values instead of with zeros */
static void telemetry(const float xm[5], const link_state_t *st, uint8_t flags, uint32_t period_cycles)
{
    if (i2c_busy) {
        i2c_failed++; /* the previous sample is still on the bus: skip this one */
        return;
    }
    abhsmc_frame_t fr;
    memset(&fr, 0, sizeof(fr));
    fr.flags = flags;
    fr.seq = telemetry_seq++;
    fr.t_ms = t_ms;
    uint8_t n = 0; /* frames in i2c_buf */
    if (xm) {
        fr.kind = ABHSMC_KIND_MOTION;
        fr.f[0] = xm[3]; fr.f[1] = st->v_r; fr.f[2] = xm[4]; fr.f[3] = st->w_r;
        abhsmc_frame_encode(&fr, i2c_buf[n++]);
        fr.kind = ABHSMC_KIND_ERRORS;
        float eth = xm[2] - st->ref[2];
        eth -= 6.2831853f * floorf((eth + 3.14159265f) / 6.2831853f);
        fr.f[0] = xm[0] - st->ref[0]; fr.f[1] = xm[1] - st->ref[1]; fr.f[2] = eth;
        fr.f[3] = hypotf(st->goal[0] - xm[0], st->goal[1] - xm[1]);
        abhsmc_frame_encode(&fr, i2c_buf[n++]);
        memset(fr.f, 0, sizeof(fr.f));
    }
    fr.kind = ABHSMC_KIND_STATUS;
    fr.controller = configured ? (uint8_t)(cfg.kind + 1u) : ABHSMC_CTRL_NONE;
    fr.neurons = configured ? cfg.n_neurons : 0;
    uint32_t permille = load_cycles_max_interval * 1000UL / period_cycles;
    fr.load_permille = permille > 0xFFFFu ? 0xFFFFu : (uint16_t)permille;
    uint32_t us = load_cycles_max_interval / (F_CPU / 1000000UL);
    fr.step_us_max = us > 0xFFFFu ? 0xFFFFu : (uint16_t)us;
    fr.serial_ok = (uint16_t)frames_ok;
    fr.serial_bad = (uint16_t)frames_bad_total();
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { fr.overruns = overruns; fr.i2c_failed = i2c_failed; }
    fr.link_losses = timeouts;
    abhsmc_frame_encode(&fr, i2c_buf[n++]);
    load_cycles_max_interval = 0;
    i2c_frame = 0;
    i2c_frames_left = n;
    i2c_busy = 1;
    i2c_start();
}

static void control_step(void)
{
    PORTB |= (1 << PB7);
    in_step = 1;
    uint32_t now, read_tick;
    uint16_t read_tcnt;
    int32_t e[2];
    uint16_t overruns_now;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        now = ticks;
        e[0] = enc[0];
        e[1] = enc[1];
        /* the time of the read: the period and the timer count in it (a compare match whose interrupt
         * waits for this block has restarted the count: its period has begun) */
        read_tcnt = TCNT1;
        read_tick = now;
        if ((TIFR1 & (1 << OCF1A)) && read_tcnt < (OCR1A >> 1))
            read_tick++;
        overruns_now = overruns;
    }
    static uint16_t overruns_seen;
    const float dt = (float)cfg.period_us * 1e-6f;
    /* the wheel speeds over the time between two reads, not over one nominal period: a step that starts
     * late (a frame being checked at the tick) or a missed period would read the counts of a longer or
     * shorter span */
    const float us_per_count = (float)TIMER1_PRESCALE * 1e6f / (float)F_CPU;
    const float dt_enc = ((float)(read_tick - enc_tick_last) * (float)cfg.period_us
                          + (float)((int32_t)read_tcnt - (int32_t)enc_tcnt_last) * us_per_count) * 1e-6f;
    float w[2];
    if (dt_enc < 0.25f * dt) {
        /* a span too short to count over (two reads almost together): the last speeds stand, and these
         * counts go into the next span */
        w[0] = w_last[0];
        w[1] = w_last[1];
    } else {
        for (uint8_t i = 0; i < 2; i++) {
            w[i] = (float)(e[i] - enc_last[i]) * (6.2831853f / (float)cfg.counts_per_rev) / dt_enc;
            enc_last[i] = e[i];
            w_last[i] = w[i];
        }
        enc_tick_last = read_tick;
        enc_tcnt_last = read_tcnt;
    }
    /* periods since the frame came: 0 = it came in the period that ends at this tick */
    uint32_t age = have_state ? now - 1u - state_tick : 0xFFFFu;
    uint8_t status = 0;
    float T[2] = {0.0f, 0.0f};
    float xm[5] = {0, 0, 0, 0, 0};
    if (configured)
        status |= LINK_ST_CONFIGURED;
    if (overruns_now != overruns_seen) {
        status |= LINK_ST_OVERRUN;
        overruns_seen = overruns_now;
    }
    uint8_t measured = 0; /* xm holds this period's measured state */
    if (configured && have_state && age < cfg.timeout_periods) {
        timed_out = 0;
        measured = 1;
        memcpy(xm, last_state.xm, sizeof(xm));
        if (cfg.flags & LINK_CFG_ENCODER_VELOCITY) {
            xm[3] = cfg.wheel_radius_m * 0.5f * (w[0] + w[1]);
            xm[4] = cfg.wheel_radius_m * (w[0] - w[1]) / (2.0f * cfg.half_track_m);
        }
        law_real out[LAW_N_OUT];
        /* the torques first; the network's update (law_update) after the answer below */
        int rc = law_output(cfg.kind, cfg.variant, gains, cfg.b1, cfg.b2, xm, last_state.ref, dt, &law, out);
        if (rc == LAW_OK && isfinite(out[LAW_OUT_T1]) && isfinite(out[LAW_OUT_T2])) {
            T[0] = out[LAW_OUT_T1];
            T[1] = out[LAW_OUT_T2];
        } else {
            status |= LINK_ST_NONFINITE | LINK_ST_BRAKE;
            law_init(&law, cfg.kind, gains, cfg.width0);
        }
    } else {
        status |= LINK_ST_BRAKE;
        if (configured && have_state && !timed_out) {
            timed_out = 1;
            timeouts++;
            /* a new start when the link returns, as a fault is for the navigator on the computer: the
             * integrators wound up before the loss (and the predictor, the network) would kick the wheels */
            law_init(&law, cfg.kind, gains, cfg.width0);
        }
        if (timed_out)
            status |= LINK_ST_TIMEOUT;
    }
    bridges_write(T[0], T[1], configured ? cfg.torque_full_scale_nm : 1.0f, status & LINK_ST_BRAKE);

    steps++;
    t_frac_us += cfg.period_us;
    t_ms += t_frac_us / 1000u;
    t_frac_us %= 1000u;
    link_output_t *o = &io_body.output;
    o->step = steps;
    o->state_seq = last_seq;
    o->status = status;
    o->age_periods = age > 0xFFFFu ? 0xFFFFu : (uint16_t)age;
    o->torque_nm[0] = T[0];
    o->torque_nm[1] = T[1];
    o->enc_counts[0] = e[0];
    o->enc_counts[1] = e[1];
    o->wheel_rad_s[0] = w[0];
    o->wheel_rad_s[1] = w[1];
    o->frames_ok = frames_ok;
    o->frames_bad = frames_bad_total();
    /* cycles since the tick: timer ticks x prescaler (a tick that came during the step: a whole period more) */
    uint16_t tc;
    uint8_t late;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { tc = TCNT1; late = (uint8_t)(ticks - now); }
    const uint32_t period_cycles = cfg.period_us * (F_CPU / 1000000UL);
    o->step_cycles = (uint32_t)tc * TIMER1_PRESCALE + (uint32_t)late * period_cycles;
    if (o->step_cycles > step_cycles_max)
        step_cycles_max = o->step_cycles;
    if (o->step_cycles > load_cycles_max_interval)
        load_cycles_max_interval = o->step_cycles;
    send_frame(LINK_T_OUTPUT, last_seq, &io_body);
    /* the telemetry after the answer: the navigation computer gets the torques first */
    if (configured && cfg.telemetry_every && ++telemetry_count >= cfg.telemetry_every) {
        telemetry_count = 0;
        uint8_t fl = 0;
        if (status & LINK_ST_BRAKE) fl |= ABHSMC_FLAG_BRAKING;
        if (status & LINK_ST_TIMEOUT) fl |= ABHSMC_FLAG_LINK_LOST;
        if (status & LINK_ST_OVERRUN) fl |= ABHSMC_FLAG_OVERRUN;
        telemetry(measured ? xm : 0, &last_state, fl, period_cycles);
    }
    /* eq. 43 for this period, after the torques are out (nothing pending after a braked or refused step:
     * law_init clears it) */
    law_update(&law, gains);

    in_step = 0;
    PORTB &= (uint8_t)~(1 << PB7);
}

int main(void)
{
    reset_flags = MCUSR;
    MCUSR = 0;
    wdt_disable();

    /* outputs: bridges braked until the first valid CONFIG and STATE */
    DDRA |= 0x0Fu;
    DDRB |= (1 << PB7);
    DDRH |= (1 << PH3) | (1 << PH4);
    TCCR4A = (1 << COM4A1) | (1 << COM4B1) | (1 << WGM41);
    TCCR4B = (1 << WGM43) | (1 << WGM42) | (1 << CS40);
    ICR4 = PWM_TOP;
    bridges_write(0, 0, 1.0f, 1);

    /* encoders: inputs with pull-ups, any edge on INT2..INT5 */
    DDRE &= (uint8_t)~((1 << PE4) | (1 << PE5));
    PORTE |= (1 << PE4) | (1 << PE5);
    DDRD &= (uint8_t)~((1 << PD2) | (1 << PD3));
    PORTD |= (1 << PD2) | (1 << PD3);
    enc_prev[0] = right_ab();
    enc_prev[1] = left_ab();
    EICRA = (1 << ISC20) | (1 << ISC30);
    EICRB = (1 << ISC40) | (1 << ISC50);
    EIMSK = (1 << INT2) | (1 << INT3) | (1 << INT4) | (1 << INT5);

    /* serial link: U2X, 1 Mbaud = 16 MHz / (8 (UBRR + 1)) exactly */
    UCSR0A = (1 << U2X0);
    UBRR0 = (uint16_t)(F_CPU / (8UL * LINK_BAUD) - 1UL);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);

    /* I2C: 400 kHz, prescaler 1 */
    TWSR = 0;
    TWBR = (uint8_t)((F_CPU / I2C_HZ - 16UL) / 2UL);
    TWCR = (1 << TWEN);

    /* control timer: CTC on OCR1A, prescaler 8; 20 ms until a CONFIG says otherwise */
    cfg.period_us = 20000u;
    cfg.counts_per_rev = 2400u;
    cfg.timeout_periods = 5u;
    TCCR1A = 0;
    TCCR1B = (1 << WGM12) | (1 << CS11);
    set_period(cfg.period_us);
    TIMSK1 = (1 << OCIE1A);

    wdt_enable(WDTO_250MS);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    for (;;) {
        wdt_reset();
        uint16_t nlen, nover;
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
        {
            nlen = rx_bad_length;
            nover = rx_overflow;
            rx_bad_length = 0;
            rx_overflow = 0;
        }
        while (nlen--)
            count_bad(LINK_E_LENGTH);
        while (nover--)
            count_bad(LINK_E_OVERFLOW);
        /* the waiting blocks, oldest first; stop at a tick so the step keeps its time */
        while (!tick_pending && (slot_len[0] || slot_len[1])) {
            uint8_t i = !slot_len[0] ? 1u : !slot_len[1] ? 0u : (uint8_t)((uint8_t)(slot_seq[1] - slot_seq[0]) > 127u);
            handle_block(slot_buf[i], slot_len[i]);
            slot_len[i] = 0;
        }
        if (tick_pending) {
            ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { tick_pending = 0; loop_tick = ticks; }
            control_step();
            continue;
        }
        /* nothing to do: sleep until the next interrupt (the UART keeps sending while idle) */
        cli();
        if (!slot_len[0] && !slot_len[1] && !tick_pending) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
