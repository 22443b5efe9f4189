// example_map.h - the small map the sketch sends at start-up (UPLOAD_MAP in abhsmc_esp32.ino; map_upload.h).
//
// Replace it with your robot's surroundings: drawn as seen from above, the TOP row (largest y) first;
// '#' occupied, '.' free, '?' unknown. This one is a 6 m x 4 m room (30 x 20 cells of 0.2 m) with the
// robot's start, the world's origin, 0.4 m in from its lower-left corner: a table near the left wall, a
// partition rising from the bottom wall, and a corner not seen yet.
#ifndef ABHSMC_ESP32_EXAMPLE_MAP_H
#define ABHSMC_ESP32_EXAMPLE_MAP_H

#include "map_upload.h"

namespace abhsmc {

static const char *const kExampleMapRows[] = {
    "##############################",
    "#............................#",
    "#.....................??????.#",
    "#.....................??????.#",
    "#.....................??????.#",
    "#.....####...................#",
    "#.....####...................#",
    "#.....####...................#",
    "#.....####........#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "##############################",
};

static const GridMap kExampleMap = {
    30, 20,        // width, height [cells]
    0.2f,          // resolution [m/cell]
    -0.4f, -0.4f,  // origin: the lower-left corner of the lower-left cell [m]
    0.0f,          // rotation [rad]
    kExampleMapRows,
};

}  // namespace abhsmc

#endif  // ABHSMC_ESP32_EXAMPLE_MAP_H
