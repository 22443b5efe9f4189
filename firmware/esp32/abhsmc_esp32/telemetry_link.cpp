// telemetry_link.cpp - see telemetry_link.h.
#include "telemetry_link.h"

#include <ctype.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

namespace abhsmc {

namespace {

const uint8_t kHaveMotion = 1u;
const uint8_t kHaveErrors = 2u;
const uint8_t kHaveStatus = 4u;
const uint8_t kTooLong = 0xFFu;  // RxSlot::len of a transaction longer than RxSlot::bytes

const char *controller_name(uint8_t code) {
  switch (code) {
    case ABHSMC_CTRL_BHSMC:
      return "bhsmc";
    case ABHSMC_CTRL_ABHSMC:
      return "abhsmc";
    case ABHSMC_CTRL_RBFN_SOSMC:
      return "rbfn_sosmc";
    default:
      return nullptr;
  }
}

// snprintf that appends at *pos and never runs past cap; returns false when the output was cut.
bool append(char *out, size_t cap, size_t *pos, const char *fmt, ...) {
  if (*pos >= cap) {
    return false;
  }
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(out + *pos, cap - *pos, fmt, ap);
  va_end(ap);
  if (n < 0 || (size_t)n >= cap - *pos) {
    *pos = cap;
    return false;
  }
  *pos += (size_t)n;
  return true;
}

// whether less than ``ms`` has passed since ``since`` (millis() wraps every 49.7 days: the difference of two
// readings is right across the wrap, a comparison of the readings themselves is not)
bool within(uint32_t now, uint32_t since, uint32_t ms) { return (uint32_t)(now - since) < ms; }

// the time one poll() may spend on Firebase pushes before it leaves the rest for the next [ms]
const uint32_t kPassBudgetMs = 500;

}  // namespace

TelemetryLink::TelemetryLink(Board &board, const LinkConfig &config)
    : board_(board), config_(config), rx_head_(0), rx_tail_(0), rx_overflow_(0), rx_count_(0) {
  memset(&counters_, 0, sizeof counters_);
  memset(&pending_, 0, sizeof pending_);
  memset(&status_, 0, sizeof status_);
  if (config_.buffer_samples == 0 || config_.buffer_samples > ABHSMC_LINK_BUFFER_SAMPLES) {
    config_.buffer_samples = ABHSMC_LINK_BUFFER_SAMPLES;
  }
  if (config_.batch_max == 0 || config_.batch_max > ABHSMC_LINK_BATCH_MAX) {
    config_.batch_max = ABHSMC_LINK_BATCH_MAX;
  }
  if (config_.backoff_min_ms == 0) {
    config_.backoff_min_ms = 1;
  }
  pending_open_ = false;
  pending_since_ms_ = 0;
  seq_started_ = false;
  last_seq16_ = 0;
  seq32_ = 0;
  head_ = 0;
  count_ = 0;
  oldest_since_ms_ = 0;
  failed_at_ms_ = 0;
  backoff_ms_ = 0;
  isolate_left_ = 0;
  batch_cap_ = ABHSMC_LINK_BATCH_MAX;
  status_at_ms_ = 0;
  status_due_ = true;
  snprintf(auth_, sizeof auth_, "Bearer %s", config_.token);
}

const char *link_config_problem(const LinkConfig &config) {
  const char *id = config.robot_id != nullptr ? config.robot_id : "";
  size_t n = strlen(id);
  if (n == 0 || n > 64 || !isalnum((unsigned char)id[0])) {
    return "the robot id must be 1 to 64 letters, digits, '_' or '-', starting with a letter or digit";
  }
  for (size_t i = 0; i < n; i++) {
    if (!isalnum((unsigned char)id[i]) && id[i] != '_' && id[i] != '-') {
      return "the robot id may hold only letters, digits, '_' and '-'";
    }
  }
  size_t t = config.token != nullptr ? strlen(config.token) : 0;
  if (t == 0) {
    return "the ingest token is empty: set it to the service's ABHSMC_INGEST_TOKEN";
  }
  if (t > kMaxTokenChars) {
    return "the ingest token is longer than the 150 characters the Authorization header holds";
  }
  return nullptr;
}

bool TelemetryLink::begin(uint8_t address) {
  if (const char *problem = link_config_problem(config_)) {
    logf("not started: %s", problem);
    return false;
  }
  status_due_ = true;  // the first status goes out at the first poll
  return board_.i2c_slave_begin(address, &TelemetryLink::i2c_trampoline, this);
}

void TelemetryLink::i2c_trampoline(void *ctx, const uint8_t *data, size_t len) {
  static_cast<TelemetryLink *>(ctx)->on_i2c(data, len);
}

void TelemetryLink::on_i2c(const uint8_t *data, size_t len) {
  rx_count_.fetch_add(1, std::memory_order_relaxed);
  uint16_t head = rx_head_.load(std::memory_order_relaxed);
  uint16_t next = (uint16_t)((head + 1u) % ABHSMC_LINK_RX_SLOTS);
  if (next == rx_tail_.load(std::memory_order_acquire)) {
    rx_overflow_.fetch_add(1, std::memory_order_relaxed);  // poll() has not kept up
    return;
  }
  if (len > sizeof rx_[0].bytes) {
    rx_[head].len = kTooLong;  // longer than any frame: poll() counts it as a bad length
  } else {
    rx_[head].len = (uint8_t)len;
    memcpy(rx_[head].bytes, data, len);
  }
  rx_head_.store(next, std::memory_order_release);
}

void TelemetryLink::poll() {
  uint16_t tail = rx_tail_.load(std::memory_order_relaxed);
  while (tail != rx_head_.load(std::memory_order_acquire)) {
    handle_frame(rx_[tail].bytes, rx_[tail].len);
    tail = (uint16_t)((tail + 1u) % ABHSMC_LINK_RX_SLOTS);
    rx_tail_.store(tail, std::memory_order_release);
  }
  counters_.i2c_transactions = rx_count_.load(std::memory_order_relaxed);
  counters_.i2c_overflow = rx_overflow_.load(std::memory_order_relaxed);
  uint32_t now = board_.millis();
  if (pending_open_ && !within(now, pending_since_ms_, config_.partial_wait_ms)) {
    finish_pending();
  }
  // one request per pass at most: a pass that posted samples leaves the status for the next, so a slow
  // service holds the loop (and the I2C frames queue up) for one request, not two
  if (!post_samples(board_.millis())) {
    post_status(board_.millis());
  }
}

void TelemetryLink::handle_frame(const uint8_t *data, size_t len) {
  abhsmc_frame_t fr;
  int rc = abhsmc_frame_decode(data, (uint16_t)len, &fr);
  if (rc != ABHSMC_FRAME_OK) {
    counters_.frames_bad++;
    switch (rc) {
      case ABHSMC_FRAME_ERR_LENGTH:
        counters_.bad_length++;
        break;
      case ABHSMC_FRAME_ERR_VERSION:
        counters_.bad_version++;
        break;
      case ABHSMC_FRAME_ERR_KIND:
        counters_.bad_kind++;
        break;
      case ABHSMC_FRAME_ERR_CRC:
        counters_.bad_crc++;
        break;
      default:
        counters_.bad_value++;
        break;
    }
    return;
  }
  counters_.frames_ok++;
  if (pending_open_ && fr.seq != last_seq16_) {
    finish_pending();
  }
  if (!pending_open_) {
    if (!seq_started_) {
      seq32_ = fr.seq;
      seq_started_ = true;
    } else if (fr.seq != last_seq16_) {
      seq32_ += (uint16_t)(fr.seq - last_seq16_);  // unwrap the 16-bit counter
    }
    last_seq16_ = fr.seq;
    memset(&pending_, 0, sizeof pending_);
    pending_.seq = seq32_;
    pending_.t_ms = fr.t_ms;
    pending_.controller = status_.controller;  // until this sample's status frame comes
    pending_open_ = true;
    pending_since_ms_ = board_.millis();
  }
  pending_.flags = fr.flags;
  if (fr.kind == ABHSMC_KIND_MOTION) {
    memcpy(pending_.f, fr.f, sizeof fr.f);
    pending_.have |= kHaveMotion;
  } else if (fr.kind == ABHSMC_KIND_ERRORS) {
    memcpy(pending_.f + 4, fr.f, sizeof fr.f);
    pending_.have |= kHaveErrors;
  } else {
    status_ = fr;
    pending_.controller = fr.controller;
    pending_.have |= kHaveStatus;
  }
  if (pending_.have == (kHaveMotion | kHaveErrors | kHaveStatus)) {
    finish_pending();
  }
}

void TelemetryLink::finish_pending() {
  pending_open_ = false;
  if ((pending_.have & (kHaveMotion | kHaveErrors)) == 0) {
    return;  // a status frame alone: nothing to plot
  }
  counters_.samples++;
  if ((pending_.have & (kHaveMotion | kHaveErrors)) != (kHaveMotion | kHaveErrors)) {
    counters_.samples_partial++;
  }
  push_sample(pending_);
}

void TelemetryLink::push_sample(const Sample &s) {
  size_t cap = config_.buffer_samples;
  if (count_ == cap) {  // full: the oldest sample goes
    head_ = (head_ + 1) % cap;
    count_--;
    counters_.samples_dropped++;
  }
  if (count_ == 0) {
    oldest_since_ms_ = board_.millis();
  }
  fifo_[(head_ + count_) % cap] = s;
  count_++;
}

size_t TelemetryLink::sample_json(const Sample &s, char *out, size_t cap) const {
  size_t pos = 0;
  bool ok = append(out, cap, &pos, "{\"t\":%lu.%03lu,\"seq\":%lu", (unsigned long)(s.t_ms / 1000u),
                   (unsigned long)(s.t_ms % 1000u), (unsigned long)s.seq);
  // %.9g prints every binary32 so that it reads back as the same float32
  if (s.have & kHaveMotion) {
    ok = ok && append(out, cap, &pos, ",\"v\":%.9g,\"vr\":%.9g,\"w\":%.9g,\"wr\":%.9g", (double)s.f[0],
                      (double)s.f[1], (double)s.f[2], (double)s.f[3]);
  }
  if (s.have & kHaveErrors) {
    ok = ok && append(out, cap, &pos, ",\"ex\":%.9g,\"ey\":%.9g,\"etheta\":%.9g,\"dist\":%.9g", (double)s.f[4],
                      (double)s.f[5], (double)s.f[6], (double)s.f[7]);
  }
  const char *name = controller_name(s.controller);
  if (name != nullptr) {
    ok = ok && append(out, cap, &pos, ",\"controller_id\":\"%s\"", name);
  }
  ok = ok && append(out, cap, &pos, "}");
  return ok ? pos : 0;
}

size_t TelemetryLink::status_json(char *out, size_t cap) const {
  size_t pos = 0;
  const LinkCounters &c = counters_;
  bool ok = append(out, cap, &pos,
                   "{\"esp32\":{\"t_ms\":%lu,\"buffered\":%lu,\"buffer_samples\":%u,\"i2c_transactions\":%lu,"
                   "\"i2c_overflow\":%lu,\"frames_ok\":%lu,\"frames_bad\":%lu,\"bad_length\":%lu,"
                   "\"bad_version\":%lu,\"bad_kind\":%lu,\"bad_crc\":%lu,\"bad_value\":%lu,\"samples\":%lu,"
                   "\"samples_partial\":%lu,\"samples_dropped\":%lu,\"samples_posted\":%lu,"
                   "\"samples_rejected\":%lu,\"posts_ok\":%lu,\"posts_failed\":%lu}",
                   (unsigned long)board_.millis(), (unsigned long)count_, (unsigned)config_.buffer_samples,
                   (unsigned long)c.i2c_transactions, (unsigned long)c.i2c_overflow, (unsigned long)c.frames_ok,
                   (unsigned long)c.frames_bad, (unsigned long)c.bad_length, (unsigned long)c.bad_version,
                   (unsigned long)c.bad_kind, (unsigned long)c.bad_crc, (unsigned long)c.bad_value,
                   (unsigned long)c.samples, (unsigned long)c.samples_partial, (unsigned long)c.samples_dropped,
                   (unsigned long)c.samples_posted, (unsigned long)c.samples_rejected, (unsigned long)c.posts_ok,
                   (unsigned long)c.posts_failed);
  if (ok && status_.kind == ABHSMC_KIND_STATUS) {
    const abhsmc_frame_t &s = status_;
    const char *name = controller_name(s.controller);
    ok = append(out, cap, &pos,
                ",\"mega\":{\"seq\":%u,\"t_ms\":%lu,\"braking\":%s,\"link_lost\":%s,\"overrun\":%s,\"goal\":%s,"
                "\"controller\":\"%s\",\"neurons\":%u,\"load\":%.3f,\"step_us_max\":%u,\"serial_ok\":%u,"
                "\"serial_bad\":%u,\"overruns\":%u,\"link_losses\":%u,\"i2c_failed\":%u}",
                (unsigned)s.seq, (unsigned long)s.t_ms, (s.flags & ABHSMC_FLAG_BRAKING) ? "true" : "false",
                (s.flags & ABHSMC_FLAG_LINK_LOST) ? "true" : "false",
                (s.flags & ABHSMC_FLAG_OVERRUN) ? "true" : "false", (s.flags & ABHSMC_FLAG_GOAL) ? "true" : "false",
                name != nullptr ? name : "none", (unsigned)s.neurons, s.load_permille / 1000.0, (unsigned)s.step_us_max,
                (unsigned)s.serial_ok, (unsigned)s.serial_bad, (unsigned)s.overruns, (unsigned)s.link_losses,
                (unsigned)s.i2c_failed);
  }
  ok = ok && append(out, cap, &pos, "}");
  return ok ? pos : 0;
}

bool TelemetryLink::permanent_refusal(int status) const {
  // the service will never take these samples (bad JSON, a refused field, too large, an id that streams
  // over zenoh): resending would block the FIFO forever. 401/403 (token), 408 and 429 (rate) are retried.
  return status >= 400 && status < 500 && status != 401 && status != 403 && status != 408 && status != 429;
}

void TelemetryLink::after_failure(uint32_t now, int status, const char *what) {
  counters_.posts_failed++;
  backoff_ms_ = backoff_ms_ == 0 ? config_.backoff_min_ms
                                 : (backoff_ms_ >= config_.backoff_max_ms / 2 ? config_.backoff_max_ms : 2 * backoff_ms_);
  failed_at_ms_ = now;
  if (status <= 0) {
    logf("%s: no answer from the service (%d); %lu samples buffered, retry in %lu ms", what, status,
         (unsigned long)count_, (unsigned long)backoff_ms_);
  } else {
    logf("%s: HTTP %d %s; retry in %lu ms", what, status, reply_, (unsigned long)backoff_ms_);
  }
}

bool TelemetryLink::post_samples(uint32_t now) {
  if (count_ == 0 || !board_.wifi_connected() || (backoff_ms_ != 0 && within(now, failed_at_ms_, backoff_ms_))) {
    return false;
  }
  size_t batch = config_.batch_max < batch_cap_ ? config_.batch_max : batch_cap_;
  if (backoff_ms_ == 0 && count_ < batch && within(now, oldest_since_ms_, config_.batch_wait_ms)) {
    return false;  // wait for a full batch, or until the oldest sample has waited batch_wait_ms
  }
  size_t cap = config_.buffer_samples;
  const HttpHeader headers[] = {{"Authorization", auth_}};
  if (config_.api == Api::Firebase) {
    // one push per sample, as Firebase clients do; up to batch_max of them in this pass, for at most
    // kPassBudgetMs (a slow service would otherwise hold the loop for batch_max requests)
    snprintf(target_, sizeof target_, "/robots/%s/telemetry.json?print=silent", config_.robot_id);
    for (uint16_t i = 0; i < config_.batch_max && count_ > 0; i++) {
      if (i > 0 && !within(board_.millis(), now, kPassBudgetMs)) {
        break;
      }
      size_t len = sample_json(fifo_[head_], body_, sizeof body_);
      int status = board_.http("POST", target_, headers, 1, body_, len, reply_, sizeof reply_);
      if (status >= 200 && status < 300) {
        counters_.samples_posted++;
        counters_.posts_ok++;
      } else if (permanent_refusal(status)) {
        counters_.samples_rejected++;
        logf("push refused for good: HTTP %d %s; sample seq %lu dropped", status, reply_,
             (unsigned long)fifo_[head_].seq);
      } else {
        after_failure(board_.millis(), status, "push");
        return true;
      }
      head_ = (head_ + 1) % cap;
      count_--;
      backoff_ms_ = 0;
    }
    oldest_since_ms_ = board_.millis();
    return true;
  }
  // a backlog (samples buffered while the service was slow or away) goes in the largest batches it takes
  size_t n = count_ <= batch ? count_ : (count_ < batch_cap_ ? count_ : batch_cap_);
  if (isolate_left_ > 0) {
    n = 1;  // a batch was refused: find the sample the service refuses, one at a time
  }
  size_t pos = 0;
  body_[pos++] = '[';
  for (size_t i = 0; i < n; i++) {
    if (i > 0) {
      body_[pos++] = ',';
    }
    size_t len = sample_json(fifo_[(head_ + i) % cap], body_ + pos, sizeof body_ - pos - 2);
    pos += len;
  }
  body_[pos++] = ']';
  body_[pos] = '\0';
  snprintf(target_, sizeof target_, "/api/robots/%s/telemetry", config_.robot_id);
  int status = board_.http("POST", target_, headers, 1, body_, pos, reply_, sizeof reply_);
  if (status >= 200 && status < 300) {
    counters_.samples_posted += (uint32_t)n;
    counters_.posts_ok++;
  } else if (status == 413 && n > 1) {
    // more samples than the service takes in one request (its ingest burst): halve the batch until a
    // post fits, and keep that size; nothing of the refused post was stored, so it is sent again
    batch_cap_ = (uint16_t)(n / 2);
    logf("batch of %lu refused as too large: HTTP 413 %s; posting at most %u samples at a time from now on",
         (unsigned long)n, reply_, (unsigned)batch_cap_);
    return true;
  } else if (permanent_refusal(status) && n > 1 && status == 422) {
    isolate_left_ = (uint16_t)n;  // all or nothing: retry these one by one so only the bad one is lost
    logf("batch refused: HTTP %d %s; resending its %lu samples one by one", status, reply_, (unsigned long)n);
    return true;
  } else if (permanent_refusal(status)) {
    counters_.samples_rejected += (uint32_t)n;
    logf("samples refused for good: HTTP %d %s; %lu dropped", status, reply_, (unsigned long)n);
  } else {
    after_failure(board_.millis(), status, "post");
    return true;
  }
  if (isolate_left_ > 0) {
    isolate_left_--;
  }
  head_ = (head_ + n) % cap;
  count_ -= n;
  backoff_ms_ = 0;
  oldest_since_ms_ = board_.millis();
  return true;
}

void TelemetryLink::post_status(uint32_t now) {
  if (config_.status_period_ms == 0 || backoff_ms_ != 0 || !board_.wifi_connected() ||
      (!status_due_ && within(now, status_at_ms_, config_.status_period_ms))) {
    return;  // not while samples fail: a dead service would cost a time-out twice per pass
  }
  status_due_ = false;
  status_at_ms_ = now;
  post_status_now();
}

bool TelemetryLink::post_status_now() {
  size_t len = status_json(body_, sizeof body_);
  snprintf(target_, sizeof target_, "/robots/%s/firmware.json?print=silent", config_.robot_id);
  const HttpHeader headers[] = {{"Authorization", auth_}};
  int status = board_.http("PUT", target_, headers, 1, body_, len, reply_, sizeof reply_);
  if (status >= 200 && status < 300) {
    counters_.status_ok++;
    return true;
  }
  counters_.status_failed++;
  logf("status write: HTTP %d %s", status, reply_);
  return false;
}

void TelemetryLink::logf(const char *fmt, ...) {
  char line[320];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(line, sizeof line, fmt, ap);
  va_end(ap);
  board_.log(line);
}

}  // namespace abhsmc
