// map_upload.cpp - see map_upload.h.
#include "map_upload.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

namespace abhsmc {

namespace {

// whether less than ``ms`` has passed since ``since`` (millis() wraps every 49.7 days: the difference of two
// readings is right across the wrap, a comparison of the readings themselves is not)
bool within(uint32_t now, uint32_t since, uint32_t ms) { return (uint32_t)(now - since) < ms; }

// snprintf that appends at *pos and never runs past cap; false when the output was cut.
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

int cell_value(char c) {
  switch (c) {
    case '#':
      return 100;
    case '.':
      return 0;
    case '?':
      return -1;
    default:
      return -2;  // not a cell
  }
}

}  // namespace

const char *grid_map_problem(const GridMap &m) {
  if (m.width == 0 || m.height == 0 || m.rows == nullptr) {
    return "the map has no cells (width, height and rows must be set)";
  }
  if (!(m.resolution_m > 0.0f) || !isfinite(m.resolution_m)) {
    return "resolution_m must be a positive number [m/cell]";
  }
  if (!isfinite(m.origin_x_m) || !isfinite(m.origin_y_m) || !isfinite(m.origin_theta_rad)) {
    return "the origin must be finite";
  }
  for (uint16_t r = 0; r < m.height; r++) {
    const char *row = m.rows[r];
    if (row == nullptr || strlen(row) != m.width) {
      return "every row must be a string of exactly `width` characters (`height` rows)";
    }
    for (uint16_t c = 0; c < m.width; c++) {
      if (cell_value(row[c]) == -2) {
        return "a cell is none of '#' (occupied), '.' (free), '?' (unknown)";
      }
    }
  }
  return nullptr;
}

size_t grid_map_json(const GridMap &m, char *out, size_t cap) {
  if (cap == 0 || grid_map_problem(m) != nullptr) {
    return 0;
  }
  size_t pos = 0;
  // %.9g: a float32 printed with 9 significant digits reads back as the same float32
  bool ok = append(out, cap, &pos,
                   "{\"info\":{\"resolution\":%.9g,\"width\":%u,\"height\":%u,"
                   "\"origin\":{\"x\":%.9g,\"y\":%.9g,\"theta\":%.9g}},\"data\":[",
                   (double)m.resolution_m, (unsigned)m.width, (unsigned)m.height, (double)m.origin_x_m,
                   (double)m.origin_y_m, (double)m.origin_theta_rad);
  // the wire's row 0 is the lowest y: the last text row
  for (int r = (int)m.height - 1; ok && r >= 0; r--) {
    const char *row = m.rows[r];
    for (uint16_t c = 0; ok && c < m.width; c++) {
      bool first = r == (int)m.height - 1 && c == 0;
      ok = append(out, cap, &pos, first ? "%d" : ",%d", cell_value(row[c]));
    }
  }
  ok = ok && append(out, cap, &pos, "]}");
  if (!ok) {
    out[0] = '\0';
    return 0;
  }
  return pos;
}

MapUpload::MapUpload(Board &board, const char *robot_id, const char *token, const GridMap &map,
                     uint32_t backoff_min_ms, uint32_t backoff_max_ms)
    : board_(board), map_(map), backoff_min_ms_(backoff_min_ms == 0 ? 1 : backoff_min_ms),
      backoff_max_ms_(backoff_max_ms), done_(false), stored_(false), attempts_(0), last_status_(0), failed_at_ms_(0),
      backoff_ms_(0), len_(0) {
  reply_[0] = '\0';
  snprintf(target_, sizeof target_, "/api/robots/%s/map", robot_id);
  snprintf(auth_, sizeof auth_, "Bearer %s", token);
  const char *problem = grid_map_problem(map_);
  if (problem != nullptr) {
    done_ = true;
    logf("map not sent: %s", problem);
    return;
  }
  len_ = grid_map_json(map_, body_, sizeof body_);
  if (len_ == 0) {
    done_ = true;
    logf("map not sent: %ux%u cells do not fit in ABHSMC_MAP_BODY_BYTES (%u bytes); raise it or send a "
         "smaller map", (unsigned)map_.width, (unsigned)map_.height, (unsigned)sizeof body_);
  }
}

void MapUpload::poll() {
  uint32_t now = board_.millis();
  if (done_ || !board_.wifi_connected() || (backoff_ms_ != 0 && within(now, failed_at_ms_, backoff_ms_))) {
    return;
  }
  const HttpHeader headers[] = {{"Authorization", auth_}};
  attempts_++;
  int status = board_.http("PUT", target_, headers, 1, body_, len_, reply_, sizeof reply_);
  last_status_ = status;
  if (status >= 200 && status < 300) {
    done_ = stored_ = true;
    logf("map stored: %ux%u cells at %.3g m/cell", (unsigned)map_.width, (unsigned)map_.height,
         (double)map_.resolution_m);
    return;
  }
  if (status >= 400 && status < 500 && status != 401 && status != 403 && status != 408 && status != 429) {
    done_ = true;  // the service will never take this body: sending it again changes nothing
    logf("map refused for good: HTTP %d %s", status, reply_);
    return;
  }
  backoff_ms_ = backoff_ms_ == 0 ? backoff_min_ms_
                                 : (backoff_ms_ >= backoff_max_ms_ / 2 ? backoff_max_ms_ : 2 * backoff_ms_);
  failed_at_ms_ = board_.millis();
  if (status <= 0) {
    logf("map: no answer from the service (%d); retry in %lu ms", status, (unsigned long)backoff_ms_);
  } else {
    logf("map: HTTP %d %s; retry in %lu ms", status, reply_, (unsigned long)backoff_ms_);
  }
}

void MapUpload::logf(const char *fmt, ...) {
  char line[320];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(line, sizeof line, fmt, ap);
  va_end(ap);
  board_.log(line);
}

}  // namespace abhsmc
