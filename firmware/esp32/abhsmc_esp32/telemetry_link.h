// telemetry_link.h - the ESP32's job, in portable C++11 behind board.h: receive the Mega's I2C
// telemetry frames (abhsmc_i2c_frame.h), validate them, assemble samples, buffer them and post them
// to the service, in batches, with retries and back-off.
//
//   Wire thread: on_i2c() copies each transaction into a small lock-free queue (single producer).
//   loop():    poll() decodes the queue (bad frames counted, never used), assembles the motion and
//              errors frames of one sequence number into a sample, keeps samples in a bounded FIFO
//              (the oldest dropped and counted when full) and posts them:
//                Api::Rest      POST /api/robots/<id>/telemetry, a JSON array of up to batch_max
//                               samples (the service stores all or none)
//                Api::Firebase  POST /robots/<id>/telemetry.json?print=silent, one sample per push
//                               (the Firebase Realtime Database REST call)
//              with "Authorization: Bearer <ingest token>". A sample leaves the FIFO only when the
//              service acknowledged it (2xx: committed) or refused it for good (400, 404, 409, 413,
//              422: counted as rejected, logged; a batch refused with 422 is resent one sample at a
//              time, one refused with 413 in halves); any other outcome (no network, 401, 429, 5xx) keeps
//              it and waits backoff_min_ms, doubling to backoff_max_ms, before the next try.
//              Every status_period_ms the Mega's status frame and the link's counters are written
//              to PUT /robots/<id>/firmware.json (a plain node of the Firebase-compatible tree).
#ifndef ABHSMC_ESP32_TELEMETRY_LINK_H
#define ABHSMC_ESP32_TELEMETRY_LINK_H

#include <atomic>
#include <stddef.h>
#include <stdint.h>

#include "abhsmc_i2c_frame.h"
#include "board.h"

#ifndef ABHSMC_LINK_BUFFER_SAMPLES
#define ABHSMC_LINK_BUFFER_SAMPLES 600  // 60 s at 10 Hz; 40 bytes each
#endif
#ifndef ABHSMC_LINK_RX_SLOTS
#define ABHSMC_LINK_RX_SLOTS 256  // I2C transactions waiting for poll(): 8.5 s of frames at 10 Hz (7 KB)
#endif
#define ABHSMC_LINK_BATCH_MAX 20
#define ABHSMC_LINK_BODY_BYTES (ABHSMC_LINK_BATCH_MAX * 240 + 16)

namespace abhsmc {

enum class Api : uint8_t { Rest = 0, Firebase = 1 };

struct LinkConfig {
  const char *robot_id = "esp32-1";   // letters, digits, '_' and '-', at most 64
  const char *token = "";             // the service's ingest token (ABHSMC_INGEST_TOKEN)
  Api api = Api::Rest;
  uint16_t batch_max = 5;             // samples per REST post (<= ABHSMC_LINK_BATCH_MAX); pushes per poll (Firebase)
  uint32_t batch_wait_ms = 500;       // post a smaller batch once its oldest sample waited this long [ms]
  uint16_t buffer_samples = ABHSMC_LINK_BUFFER_SAMPLES;  // FIFO bound (<= ABHSMC_LINK_BUFFER_SAMPLES)
  uint32_t backoff_min_ms = 250;      // first retry delay after a failed post [ms]
  uint32_t backoff_max_ms = 8000;     // retry delay cap [ms]
  uint32_t partial_wait_ms = 250;     // a sample missing a frame is kept (partial) after this long [ms]
  uint32_t status_period_ms = 1000;   // firmware status node write period [ms]; 0: never
};

struct LinkCounters {
  uint32_t i2c_transactions;  // transactions received
  uint32_t i2c_overflow;      // transactions lost: the queue was full (poll() did not keep up)
  uint32_t frames_ok;
  uint32_t frames_bad;        // the sum of the five below
  uint32_t bad_length, bad_version, bad_kind, bad_crc, bad_value;
  uint32_t samples;           // samples assembled
  uint32_t samples_partial;   // of which a motion or errors frame was missing
  uint32_t samples_dropped;   // dropped from a full FIFO (the oldest first)
  uint32_t samples_posted;    // acknowledged by the service
  uint32_t samples_rejected;  // refused for good by the service (4xx other than 401/408/429)
  uint32_t posts_ok, posts_failed;
  uint32_t status_ok, status_failed;
};

struct Sample {
  uint32_t seq;      // the Mega's 16-bit counter, unwrapped
  uint32_t t_ms;     // Mega time stamp [ms]
  uint8_t flags;     // ABHSMC_FLAG_*
  uint8_t controller;
  uint8_t have;      // bit 0 motion, bit 1 errors
  float f[8];        // v, v_r, omega, omega_r, e_x, e_y, e_theta, distance
};

// The longest ingest token the link sends (its Authorization header is "Bearer " + the token).
const size_t kMaxTokenChars = 150;

// Why `config` cannot be used (nullptr: it can): a robot id that is not 1 to 64 letters, digits, '_' or '-'
// starting with a letter or digit (the service's rule; it goes into the request path), or a token empty or
// longer than the Authorization header holds. One line, for the serial log.
const char *link_config_problem(const LinkConfig &config);

class TelemetryLink {
 public:
  TelemetryLink(Board &board, const LinkConfig &config);

  // Start the I2C slave (board.i2c_slave_begin) at `address`; false, with the reason logged, when the
  // configuration cannot be used (link_config_problem) and nothing would ever be posted.
  bool begin(uint8_t address = ABHSMC_I2C_ADDRESS);
  // One received I2C transaction (any context, one producer).
  void on_i2c(const uint8_t *data, size_t len);
  // The work of one loop() pass: decode, assemble, and one request at most (a post, else the status).
  void poll();

  const LinkCounters &counters() const { return counters_; }
  size_t buffered() const { return count_; }
  // Nothing left to do: no transaction queued, no sample being assembled, none waiting to be posted.
  bool idle() const {
    return rx_tail_.load() == rx_head_.load() && !pending_open_ && count_ == 0;
  }
  // Write the firmware status node now (the host build does at exit); true when the service took it.
  bool post_status_now();
  // The newest status frame (kind 0 before the first one).
  const abhsmc_frame_t &status() const { return status_; }
  // The JSON of one sample as it is posted (exposed for the host build's self-check).
  size_t sample_json(const Sample &s, char *out, size_t cap) const;
  // The counters and the Mega's status as the JSON of the firmware node.
  size_t status_json(char *out, size_t cap) const;

 private:
  struct RxSlot {
    uint8_t len;
    uint8_t bytes[32];
  };

  static void i2c_trampoline(void *ctx, const uint8_t *data, size_t len);
  void handle_frame(const uint8_t *data, size_t len);
  void finish_pending();
  void push_sample(const Sample &s);
  bool post_samples(uint32_t now);  // true when it made a request
  void post_status(uint32_t now);
  bool permanent_refusal(int status) const;
  void after_failure(uint32_t now, int status, const char *what);
  void logf(const char *fmt, ...);

  Board &board_;
  LinkConfig config_;
  LinkCounters counters_;

  RxSlot rx_[ABHSMC_LINK_RX_SLOTS];
  std::atomic<uint16_t> rx_head_;  // written by the producer (on_i2c)
  std::atomic<uint16_t> rx_tail_;  // written by the consumer (poll)
  std::atomic<uint32_t> rx_overflow_;
  std::atomic<uint32_t> rx_count_;

  Sample pending_;
  bool pending_open_;
  uint32_t pending_since_ms_;
  bool seq_started_;
  uint16_t last_seq16_;
  uint32_t seq32_;

  Sample fifo_[ABHSMC_LINK_BUFFER_SAMPLES];
  size_t head_;   // oldest
  size_t count_;
  uint32_t oldest_since_ms_;

  abhsmc_frame_t status_;
  uint32_t failed_at_ms_;  // the last failed post (the next waits backoff_ms_ after it)
  uint32_t backoff_ms_;
  uint16_t isolate_left_;  // samples still to post one by one after a refused batch
  uint16_t batch_cap_;     // samples per REST post at most: ABHSMC_LINK_BATCH_MAX, halved by each 413 (too large)
  uint32_t status_at_ms_;  // the last status post
  bool status_due_;        // a status post is due at the next poll whatever the time
  char body_[ABHSMC_LINK_BODY_BYTES];
  char reply_[256];
  char target_[160];
  char auth_[kMaxTokenChars + 8];  // "Bearer " + the token
};

}  // namespace abhsmc

#endif  // ABHSMC_ESP32_TELEMETRY_LINK_H
