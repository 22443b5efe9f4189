/* The serial link between the navigation computer and the Arduino Mega 2560.
 *
 * Wire format (docs/firmware.md, "Serial frames"): every frame is a packet
 *
 *     [version u8][type u8][seq u8][payload: fixed length per type][crc16 u16 LE]
 *
 * encoded with COBS (Consistent Overhead Byte Stuffing) and followed by one 0x00 delimiter; a sender
 * also puts a 0x00 before each frame so a receiver resynchronises after noise.  The CRC is
 * CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection) over version, type, seq and payload.
 * Numbers are little-endian; reals are IEEE-754 float32.
 *
 * The same file compiles for the ATmega2560 (avr-gcc) and for the host (gcc, used by the tests to
 * check the Python codec against this one).  No allocation, no libc beyond string.h and math.h.
 */
#ifndef ABHSMC_LINK_H
#define ABHSMC_LINK_H

#include <stddef.h>
#include <stdint.h>

#include "law_layout.h" /* the kernel layout, generated from controller/kernel_abi.py */

#define LINK_VERSION 1u

/* frame types: host -> board */
#define LINK_T_CONFIG 0x01u /* controller, period, robot constants, the whole gain vector */
#define LINK_T_GAIN 0x02u   /* one gain of the vector, range-checked */
#define LINK_T_STATE 0x03u  /* measured state, reference, v_r, omega_r, goal: one per control period */
#define LINK_T_QUERY 0x04u  /* ask for a STATUS frame */
/* frame types: board -> host */
#define LINK_T_OUTPUT 0x81u /* torques and counters of one control step */
#define LINK_T_STATUS 0x82u /* error counters, memory, timing */

#define LINK_NG LAW_NG   /* length of the gain vector (controller/kernel_abi.py NG, via law_layout.h) */
#define LINK_HEADER 3    /* version, type, seq */
#define LINK_CRC 2
#define LINK_MAX_PAYLOAD LINK_LEN_CONFIG
#define LINK_MAX_PACKET (LINK_HEADER + LINK_MAX_PAYLOAD + LINK_CRC)
/* COBS adds one byte per 254 and one in front; plus the delimiter */
#define LINK_MAX_WIRE (LINK_MAX_PACKET + LINK_MAX_PACKET / 254 + 2)
/* what link_encode writes for the longest frame: the leading delimiter, COBS's code byte (one more per
 * 254 started), the packet and the trailing delimiter */
#define LINK_MAX_ENCODED (LINK_MAX_PACKET + LINK_MAX_PACKET / 254 + 3)

/* payload lengths [bytes] */
#define LINK_LEN_CONFIG (40 + 4 * LINK_NG) /* 40 bytes of settings, then the gain vector */
#define LINK_LEN_GAIN 8
#define LINK_LEN_STATE 76
#define LINK_LEN_QUERY 0
#define LINK_LEN_OUTPUT 48
#define LINK_LEN_STATUS 58

/* CONFIG flags */
#define LINK_CFG_ENCODER_VELOCITY 0x01u /* the law uses v, omega from the wheel encoders, not the frame's */

/* OUTPUT status bits */
#define LINK_ST_CONFIGURED 0x01u /* a valid CONFIG was received: the law runs */
#define LINK_ST_BRAKE 0x02u      /* motors braked (not configured, link timed out, or bad law output) */
#define LINK_ST_TIMEOUT 0x04u    /* no valid STATE frame within timeout_periods */
#define LINK_ST_OVERRUN 0x08u    /* the previous step did not end within its period */
#define LINK_ST_NONFINITE 0x10u  /* the law returned a non-finite torque: braked, law state reset */

/* parse results (each bad one is counted on the board) */
enum link_error {
    LINK_OK = 0,
    LINK_E_COBS = 1,      /* not a valid COBS block (a zero code, or a run past the end) */
    LINK_E_LENGTH = 2,    /* shorter than header + CRC, or payload length wrong for its type */
    LINK_E_CRC = 3,       /* CRC mismatch */
    LINK_E_VERSION = 4,   /* another version of this format */
    LINK_E_TYPE = 5,      /* unknown frame type, or one the receiver does not accept */
    LINK_E_NONFINITE = 6, /* NaN or infinite number in the payload */
    LINK_E_RANGE = 7,     /* a value outside its safe range (gains, period, neurons, ...) */
    LINK_E_OVERFLOW = 8,  /* frame longer than the receive buffer */
    LINK_N_ERRORS = 9
};

typedef struct {
    uint8_t kind;      /* 0 BHSMC, 1 ABHSMC, 2 RBFN-SOSMC (controller/_kernels.py KIND_*) */
    uint8_t variant;   /* 0 literal, 1 corrected */
    uint8_t flags;     /* LINK_CFG_* */
    uint8_t n_neurons; /* hidden neurons (0 for BHSMC); equals G[G_N_NEURONS] */
    uint32_t period_us;        /* control period [us] */
    uint16_t timeout_periods;  /* brake after this many periods without a valid STATE frame */
    uint16_t telemetry_every;  /* I2C telemetry every n-th period (0: none) */
    float b1;                  /* nominal heading input gain L/(rJ) [rad/(s^2 N m)] */
    float b2;                  /* nominal translational input gain 1/(rm) [m/(s^2 N m)] */
    float width0;              /* initial RBF width */
    float torque_full_scale_nm; /* wheel torque [N m] at 100 % PWM duty */
    uint16_t counts_per_rev;   /* encoder counts per wheel revolution (quadrature, x4) */
    uint16_t reserved;
    float wheel_radius_m;      /* r [m] */
    float half_track_m;        /* L [m] */
    float gains[LINK_NG];      /* the gain vector, layout of controller/_kernels.py G_* (G_TLIM may be +inf) */
} link_config_t;

typedef struct {
    uint8_t index; /* position in the gain vector */
    float value;
} link_gain_t;

typedef struct {
    uint32_t t_ms;   /* sender's clock [ms] */
    float xm[5];     /* measured [x m, y m, theta rad, v m/s, omega rad/s] */
    float ref[9];    /* [x_r, y_r, theta_r, x_r', y_r', theta_r', x_r'', y_r'', theta_r''] */
    float v_r;       /* reference speed [m/s] */
    float w_r;       /* reference yaw rate [rad/s] */
    float goal[2];   /* goal [x m, y m] */
} link_state_t;

typedef struct {
    uint32_t step;         /* control steps since reset */
    uint8_t state_seq;     /* seq of the STATE frame the step used */
    uint8_t status;        /* LINK_ST_* */
    uint16_t age_periods;  /* periods since that STATE frame arrived */
    uint32_t step_cycles;  /* CPU cycles of the step (timer ticks x prescaler) */
    float torque_nm[2];    /* [T1 right, T2 left] commanded [N m] */
    int32_t enc_counts[2]; /* encoder counters [right, left] */
    float wheel_rad_s[2];  /* wheel speeds from the encoders over the last period [rad/s] */
    uint32_t frames_ok;    /* valid frames received */
    uint32_t frames_bad;   /* bad frames received (all kinds) */
} link_output_t;

typedef struct {
    uint32_t frames_ok;
    uint16_t bad[LINK_N_ERRORS]; /* per enum link_error (index 0 unused: gain frames applied) */
    uint16_t overruns;           /* steps that did not end within their period */
    uint16_t timeouts;           /* times the link timed out (brake engaged) */
    uint16_t stack_peak_bytes;   /* deepest stack use since reset (painted-SRAM scan) */
    uint16_t static_ram_bytes;   /* .data + .bss */
    uint8_t reset_flags;         /* MCUSR at boot: 1 power-on, 2 external, 4 brown-out, 8 watchdog */
    uint8_t configured;
    uint16_t gains_applied;      /* GAIN frames applied */
    uint32_t steps;
    uint32_t step_cycles_max;
    uint32_t f_cpu_hz;
    uint32_t period_us;
    uint32_t i2c_frames;         /* telemetry frames sent over I2C */
    uint16_t i2c_errors;         /* telemetry frames not acknowledged */
    uint16_t reserved;
} link_status_t;

typedef union {
    link_config_t config;
    link_gain_t gain;
    link_state_t state;
    link_output_t output;
    link_status_t status;
} link_body_t;

uint16_t link_crc16(const uint8_t *data, size_t n);
/* COBS: return the encoded length (no delimiter) / the decoded length, or 0 on a bad block */
size_t link_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
size_t link_cobs_decode(const uint8_t *in, size_t n, uint8_t *out);
/* payload length of a type, -1 if unknown */
int link_payload_length(uint8_t type);
/* 1 if n is the COBS block length of some frame type (packet length + 1) */
int link_block_length_ok(size_t n);

/* Build the wire bytes of one frame (leading 0x00, COBS block, trailing 0x00) into out
 * (LINK_MAX_ENCODED bytes); return their number. */
size_t link_encode(uint8_t type, uint8_t seq, const link_body_t *body, uint8_t *out);
/* Check and unpack a decoded packet (between two delimiters, COBS already undone).  Checks length,
 * CRC, version, type and that every real is finite (G_TLIM of a CONFIG may be +inf); does NOT check
 * ranges (link_check_config / link_check_gain do). */
enum link_error link_parse(const uint8_t *pkt, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body);
/* Same from wire bytes of one COBS block (no delimiters). */
enum link_error link_decode(const uint8_t *block, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body);
/* Same, decoding the block in place (COBS never writes ahead of where it reads): no packet copy on the
 * stack; the block's bytes are overwritten. */
enum link_error link_decode_inplace(uint8_t *block, size_t n, uint8_t *type, uint8_t *seq, link_body_t *body);

/* Safe ranges (from the generated gain tables): LINK_OK or LINK_E_RANGE. max_neurons: the build's limit */
enum link_error link_check_config(const link_config_t *c, uint8_t max_neurons);
enum link_error link_check_gain(uint8_t kind, const float gains[LINK_NG], const link_gain_t *g);

/* Incremental receiver: feed bytes one at a time; returns 1 when a delimiter ends a complete block
 * (in buf, length in *n), -1 when it ends a block longer than buf (dropped), 0 otherwise.  Safe to
 * call from an interrupt. */
typedef struct {
    uint8_t buf[LINK_MAX_WIRE];
    uint16_t len;
    uint8_t overflow;
} link_rx_t;
int link_rx_byte(link_rx_t *rx, uint8_t byte, uint16_t *n);

#endif
