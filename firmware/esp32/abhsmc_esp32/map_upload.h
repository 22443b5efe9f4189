// map_upload.h - the robot's map sent once at start-up, in portable C++11 behind board.h.
//
// A robot that posts over HTTP serves no map of its own; the page draws its trail on a map once the robot
// has sent one (docs/esp32.md, "Sending the robot's map"). MapUpload sends a small grid defined in the
// sketch (example_map.h) as an OccupancyGrid body:
//     PUT /api/robots/<id>/map   {"info":{"resolution":R,"width":W,"height":H,"origin":{"x":..,"y":..,"theta":..}},
//                                 "data":[row-major cells from the lower-left, -1 unknown, 0 free, 100 occupied]}
// with "Authorization: Bearer <ingest token>". poll() makes at most one request per call: a 2xx is done
// (stored); a refusal resending cannot change (4xx other than 401, 403, 408, 429) is logged and done (not
// stored); anything else (no network, a wrong token, 429, 5xx) is retried after backoff_min_ms, doubling
// to backoff_max_ms, as the telemetry link does.
#ifndef ABHSMC_ESP32_MAP_UPLOAD_H
#define ABHSMC_ESP32_MAP_UPLOAD_H

#include <stddef.h>
#include <stdint.h>

#include "board.h"

#ifndef ABHSMC_MAP_BODY_BYTES
#define ABHSMC_MAP_BODY_BYTES 8192  // the JSON body: about 2000 cells at 4 characters each
#endif

namespace abhsmc {

// A grid drawn as text, the way it looks from above: `rows` holds `height` strings of `width` characters,
// the TOP row (largest y) first. '#' occupied (100), '.' free (0), '?' unknown (-1).
struct GridMap {
  uint16_t width;            // cells along x
  uint16_t height;           // cells along y
  float resolution_m;        // cell edge [m/cell]
  float origin_x_m;          // world position of the lower-left corner of the lower-left cell [m]
  float origin_y_m;
  float origin_theta_rad;    // the grid's rotation in the world [rad]
  const char *const *rows;
};

// nullptr when `m` is a well-formed map, else what is wrong with it (for the log).
const char *grid_map_problem(const GridMap &m);
// The OccupancyGrid JSON of `m` in `out` (NUL-terminated); its length, or 0 when `m` is malformed or the
// JSON needs more than `cap - 1` bytes.
size_t grid_map_json(const GridMap &m, char *out, size_t cap);

class MapUpload {
 public:
  MapUpload(Board &board, const char *robot_id, const char *token, const GridMap &map,
            uint32_t backoff_min_ms = 250, uint32_t backoff_max_ms = 8000);
  // One attempt when one is due (nothing once done()).
  void poll();
  // The service stored the map, or refused it for good (or the map could not be written): nothing more to do.
  bool done() const { return done_; }
  // The service answered 2xx: the map is stored (GET /api/robots/<id>/map serves it).
  bool stored() const { return stored_; }
  uint32_t attempts() const { return attempts_; }
  // The last HTTP status (<= 0: no answer; 0 before the first attempt).
  int last_status() const { return last_status_; }

 private:
  void logf(const char *fmt, ...);

  Board &board_;
  const GridMap &map_;
  uint32_t backoff_min_ms_, backoff_max_ms_;
  bool done_, stored_;
  uint32_t attempts_;
  int last_status_;
  uint32_t failed_at_ms_, backoff_ms_;  // the last failed attempt, and the wait after it (0: none)
  size_t len_;
  char body_[ABHSMC_MAP_BODY_BYTES];
  char reply_[256];
  char target_[160];
  char auth_[160];
};

}  // namespace abhsmc

#endif  // ABHSMC_ESP32_MAP_UPLOAD_H
