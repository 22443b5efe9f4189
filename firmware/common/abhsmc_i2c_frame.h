/*
 * abhsmc_i2c_frame.h - the telemetry frames the Arduino Mega 2560 (I2C master) writes to the
 * ESP32 (I2C slave, 7-bit address ABHSMC_I2C_ADDRESS). Shared by both sketches; C99 and C++.
 *
 * One telemetry sample is three frames, each one I2C write transaction of ABHSMC_FRAME_BYTES = 27
 * bytes (the AVR Wire library buffers 32 bytes per transaction, the ESP32 Wire slave 128):
 *
 *   kind 1, MOTION:  v [m/s], v_r [m/s], omega [rad/s], omega_r [rad/s]
 *   kind 2, ERRORS:  e_x [m], e_y [m], e_theta [rad], distance to goal [m]
 *   kind 3, STATUS:  controller, control load, step time, counters
 *
 * The three frames of a sample carry the same sequence number and Mega time stamp; the Mega sends
 * them back to back, in that order, at ABHSMC_TELEMETRY_RATE_HZ (10 Hz: 30 transactions, 810 bytes/s;
 * at 100 kHz a frame occupies the bus about 2.5 ms, at 400 kHz about 0.7 ms).
 *
 * Byte layout (all multi-byte fields little-endian, floats IEEE-754 binary32):
 *
 *   offset size field
 *    0     1    version    ABHSMC_FRAME_VERSION (1); a receiver refuses any other
 *    1     1    kind       1 MOTION, 2 ERRORS, 3 STATUS
 *    2     1    flags      ABHSMC_FLAG_* (state at the sampled control step)
 *    3     2    seq        sample counter, +1 per sample, wraps at 65536
 *    5     4    t_ms       Mega millis() at the sampled control step [ms]
 *    9    16    payload    four float32 (MOTION, ERRORS) or the status block (STATUS)
 *   25     2    crc        CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..24
 *
 * STATUS payload (offsets from the frame start):
 *    9     1    controller ABHSMC_CTRL_* (which law runs)
 *   10     1    neurons    RBF neurons of the adaptive law (0 for BHSMC)
 *   11     2    load_permille    max over the sample interval of step time / control period, x1000
 *                                (over 1000: a step overran its period)
 *   13     2    step_us_max      max control-step time over the sample interval [us] (saturates)
 *   15     2    serial_ok        valid frames received from the navigation computer (wraps)
 *   17     2    serial_bad       refused serial frames: CRC, framing, version, range (wraps)
 *   19     2    overruns         control steps that overran their period (wraps)
 *   21     2    link_losses      times the serial link timed out and the robot braked (wraps)
 *   23     2    i2c_failed       telemetry frames whose I2C write failed (NACK, bus error; wraps)
 *
 * A receiver validates each frame (length, version, kind, CRC, finite floats, distance >= 0) and
 * counts the bad ones; it never acts on a frame that failed.
 *
 * Sending one frame from the Mega (Arduino Wire, master):
 *
 *   uint8_t buf[ABHSMC_FRAME_BYTES];
 *   abhsmc_frame_encode(&fr, buf);
 *   Wire.beginTransmission(ABHSMC_I2C_ADDRESS);
 *   Wire.write(buf, ABHSMC_FRAME_BYTES);
 *   if (Wire.endTransmission() != 0) i2c_failed++;   // NACK or bus error: counted, next frame goes on
 */
#ifndef ABHSMC_I2C_FRAME_H
#define ABHSMC_I2C_FRAME_H

#include <stdint.h>
#include <string.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ABHSMC_FRAME_VERSION 1u
#define ABHSMC_FRAME_BYTES 27u
#define ABHSMC_FRAME_PAYLOAD_OFFSET 9u
#define ABHSMC_FRAME_CRC_OFFSET 25u
#define ABHSMC_I2C_ADDRESS 0x42u
#define ABHSMC_TELEMETRY_RATE_HZ 10u

/* kinds */
#define ABHSMC_KIND_MOTION 1u
#define ABHSMC_KIND_ERRORS 2u
#define ABHSMC_KIND_STATUS 3u

/* flags (byte 2); unknown bits are reserved, sent as 0 and ignored by receivers */
#define ABHSMC_FLAG_BRAKING 0x01u    /* the H-bridges are braking (link lost, goal reached, stop) */
#define ABHSMC_FLAG_LINK_LOST 0x02u  /* no valid serial frame within the link time-out */
#define ABHSMC_FLAG_OVERRUN 0x04u    /* a control step overran its period during the sample interval */
#define ABHSMC_FLAG_GOAL 0x08u       /* the goal is reached */

/* controller ids (STATUS byte 9), the names the service knows them by in the comment */
#define ABHSMC_CTRL_NONE 0u       /* no law running (braking before the first command) */
#define ABHSMC_CTRL_BHSMC 1u      /* "bhsmc" */
#define ABHSMC_CTRL_ABHSMC 2u     /* "abhsmc" */
#define ABHSMC_CTRL_RBFN_SOSMC 3u /* "rbfn_sosmc" */

/* decode results */
#define ABHSMC_FRAME_OK 0
#define ABHSMC_FRAME_ERR_LENGTH (-1)  /* not ABHSMC_FRAME_BYTES long */
#define ABHSMC_FRAME_ERR_VERSION (-2) /* another frame version */
#define ABHSMC_FRAME_ERR_KIND (-3)    /* unknown kind */
#define ABHSMC_FRAME_ERR_CRC (-4)     /* CRC mismatch */
#define ABHSMC_FRAME_ERR_VALUE (-5)   /* a NaN or infinite float, or a negative distance */

typedef struct {
  uint8_t kind;
  uint8_t flags;
  uint16_t seq;
  uint32_t t_ms;
  float f[4]; /* MOTION: v, v_r, omega, omega_r; ERRORS: e_x, e_y, e_theta, distance; STATUS: unused */
  /* STATUS fields (zero in other kinds) */
  uint8_t controller;
  uint8_t neurons;
  uint16_t load_permille;
  uint16_t step_us_max;
  uint16_t serial_ok;
  uint16_t serial_bad;
  uint16_t overruns;
  uint16_t link_losses;
  uint16_t i2c_failed;
} abhsmc_frame_t;

/* CRC-16/CCITT-FALSE, bitwise (no table: 27 bytes at 10 Hz). crc16("123456789") == 0x29B1. */
static inline uint16_t abhsmc_crc16(const uint8_t *data, uint16_t len) {
  uint16_t crc = 0xFFFFu;
  for (uint16_t i = 0; i < len; i++) {
    crc ^= (uint16_t)((uint16_t)data[i] << 8);
    for (uint8_t b = 0; b < 8; b++) {
      crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

static inline void abhsmc_put_u16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)(v >> 8);
}

static inline void abhsmc_put_u32(uint8_t *p, uint32_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)((v >> 8) & 0xFFu);
  p[2] = (uint8_t)((v >> 16) & 0xFFu);
  p[3] = (uint8_t)(v >> 24);
}

static inline uint16_t abhsmc_get_u16(const uint8_t *p) {
  return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static inline uint32_t abhsmc_get_u32(const uint8_t *p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static inline void abhsmc_put_f32(uint8_t *p, float v) {
  uint32_t u;
  memcpy(&u, &v, 4); /* float is binary32 on AVR, ESP32 and the host */
  abhsmc_put_u32(p, u);
}

static inline float abhsmc_get_f32(const uint8_t *p) {
  uint32_t u = abhsmc_get_u32(p);
  float v;
  memcpy(&v, &u, 4);
  return v;
}

/* finite binary32: exponent bits not all ones (no isfinite(): AVR float and double are the same) */
static inline int abhsmc_f32_bits_finite(const uint8_t *p) {
  return (abhsmc_get_u32(p) & 0x7F800000ul) != 0x7F800000ul;
}

/* Write frame `fr` into out[ABHSMC_FRAME_BYTES]; returns ABHSMC_FRAME_BYTES. */
static inline uint8_t abhsmc_frame_encode(const abhsmc_frame_t *fr, uint8_t *out) {
  uint8_t *pl = out + ABHSMC_FRAME_PAYLOAD_OFFSET;
  out[0] = (uint8_t)ABHSMC_FRAME_VERSION;
  out[1] = fr->kind;
  out[2] = fr->flags;
  abhsmc_put_u16(out + 3, fr->seq);
  abhsmc_put_u32(out + 5, fr->t_ms);
  if (fr->kind == ABHSMC_KIND_STATUS) {
    pl[0] = fr->controller;
    pl[1] = fr->neurons;
    abhsmc_put_u16(pl + 2, fr->load_permille);
    abhsmc_put_u16(pl + 4, fr->step_us_max);
    abhsmc_put_u16(pl + 6, fr->serial_ok);
    abhsmc_put_u16(pl + 8, fr->serial_bad);
    abhsmc_put_u16(pl + 10, fr->overruns);
    abhsmc_put_u16(pl + 12, fr->link_losses);
    abhsmc_put_u16(pl + 14, fr->i2c_failed);
  } else {
    for (uint8_t i = 0; i < 4; i++) {
      abhsmc_put_f32(pl + 4 * i, fr->f[i]);
    }
  }
  abhsmc_put_u16(out + ABHSMC_FRAME_CRC_OFFSET, abhsmc_crc16(out, ABHSMC_FRAME_CRC_OFFSET));
  return (uint8_t)ABHSMC_FRAME_BYTES;
}

/* Validate and decode `len` received bytes into *fr; returns ABHSMC_FRAME_OK or an ABHSMC_FRAME_ERR_*. */
static inline int abhsmc_frame_decode(const uint8_t *in, uint16_t len, abhsmc_frame_t *fr) {
  const uint8_t *pl = in + ABHSMC_FRAME_PAYLOAD_OFFSET;
  if (len != ABHSMC_FRAME_BYTES) {
    return ABHSMC_FRAME_ERR_LENGTH;
  }
  if (in[0] != ABHSMC_FRAME_VERSION) {
    return ABHSMC_FRAME_ERR_VERSION;
  }
  if (abhsmc_get_u16(in + ABHSMC_FRAME_CRC_OFFSET) != abhsmc_crc16(in, ABHSMC_FRAME_CRC_OFFSET)) {
    return ABHSMC_FRAME_ERR_CRC;
  }
  if (in[1] < ABHSMC_KIND_MOTION || in[1] > ABHSMC_KIND_STATUS) {
    return ABHSMC_FRAME_ERR_KIND;
  }
  memset(fr, 0, sizeof(*fr));
  fr->kind = in[1];
  fr->flags = in[2];
  fr->seq = abhsmc_get_u16(in + 3);
  fr->t_ms = abhsmc_get_u32(in + 5);
  if (fr->kind == ABHSMC_KIND_STATUS) {
    fr->controller = pl[0];
    fr->neurons = pl[1];
    fr->load_permille = abhsmc_get_u16(pl + 2);
    fr->step_us_max = abhsmc_get_u16(pl + 4);
    fr->serial_ok = abhsmc_get_u16(pl + 6);
    fr->serial_bad = abhsmc_get_u16(pl + 8);
    fr->overruns = abhsmc_get_u16(pl + 10);
    fr->link_losses = abhsmc_get_u16(pl + 12);
    fr->i2c_failed = abhsmc_get_u16(pl + 14);
    return ABHSMC_FRAME_OK;
  }
  for (uint8_t i = 0; i < 4; i++) {
    if (!abhsmc_f32_bits_finite(pl + 4 * i)) {
      return ABHSMC_FRAME_ERR_VALUE;
    }
    fr->f[i] = abhsmc_get_f32(pl + 4 * i);
  }
  if (fr->kind == ABHSMC_KIND_ERRORS && !(fr->f[3] >= 0.0f)) {
    return ABHSMC_FRAME_ERR_VALUE;
  }
  return ABHSMC_FRAME_OK;
}

#ifdef __cplusplus
}
#endif

#endif /* ABHSMC_I2C_FRAME_H */
