/* Host program for the frame tests: reads hex lines from stdin; a line "E kind seq t_ms flags a b c d"
 * (motion/errors) or "S seq t_ms flags controller neurons c0..c6" (status) is encoded and printed as
 * hex; a line "D <hex>" is decoded and printed as "rc kind seq t_ms flags v0 v1 v2 v3 controller
 * neurons c0..c6" (floats as %.9g, enough to round-trip binary32). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "abhsmc_i2c_frame.h"

int main(void) {
  char line[512];
  while (fgets(line, sizeof line, stdin)) {
    abhsmc_frame_t fr;
    uint8_t buf[64];
    memset(&fr, 0, sizeof fr);
    if (line[0] == 'E' || line[0] == 'S') {
      unsigned kind = ABHSMC_KIND_STATUS, seq, flags, c[9];
      unsigned long t;
      if (line[0] == 'E') {
        if (sscanf(line + 1, "%u %u %lu %u %f %f %f %f", &kind, &seq, &t, &flags, &fr.f[0], &fr.f[1], &fr.f[2],
                   &fr.f[3]) != 8) return 2;
      } else {
        if (sscanf(line + 1, "%u %lu %u %u %u %u %u %u %u %u %u %u", &seq, &t, &flags, &c[0], &c[1], &c[2], &c[3],
                   &c[4], &c[5], &c[6], &c[7], &c[8]) != 12) return 2;
        fr.controller = (uint8_t)c[0]; fr.neurons = (uint8_t)c[1]; fr.load_permille = (uint16_t)c[2];
        fr.step_us_max = (uint16_t)c[3]; fr.serial_ok = (uint16_t)c[4]; fr.serial_bad = (uint16_t)c[5];
        fr.overruns = (uint16_t)c[6]; fr.link_losses = (uint16_t)c[7]; fr.i2c_failed = (uint16_t)c[8];
      }
      fr.kind = (uint8_t)kind; fr.seq = (uint16_t)seq; fr.t_ms = (uint32_t)t; fr.flags = (uint8_t)flags;
      uint8_t n = abhsmc_frame_encode(&fr, buf);
      for (uint8_t i = 0; i < n; i++) printf("%02x", buf[i]);
      printf("\n");
    } else if (line[0] == 'D') {
      uint16_t n = 0;
      const char *p = line + 2;
      unsigned byte;
      while (n < sizeof buf && sscanf(p, "%2x", &byte) == 1) { buf[n++] = (uint8_t)byte; p += 2; }
      int rc = abhsmc_frame_decode(buf, n, &fr);
      printf("%d %u %u %lu %u %.9g %.9g %.9g %.9g %u %u %u %u %u %u %u %u %u\n", rc, fr.kind, fr.seq,
             (unsigned long)fr.t_ms, fr.flags, fr.f[0], fr.f[1], fr.f[2], fr.f[3], fr.controller, fr.neurons,
             fr.load_permille, fr.step_us_max, fr.serial_ok, fr.serial_bad, fr.overruns, fr.link_losses,
             fr.i2c_failed);
    }
    fflush(stdout);
  }
  return 0;
}
