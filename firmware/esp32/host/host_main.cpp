// host_main.cpp - the ESP32 telemetry link on a host: I2C frames from stdin (or --input FILE, a FIFO),
// posted to a running `abhsmc serve`. The ingest token comes from the environment
// (ABHSMC_INGEST_TOKEN), never from the command line (other users can read a process's arguments).
//
//   abhsmc_esp32_host --host 127.0.0.1 --port 8000 --robot esp32-1 [--api rest|firebase] [--map example] < frames.bin
//
// With --map example it first sends the sketch's map (example_map.h) as the sketch does with UPLOAD_MAP
// (map_upload.h), beside the telemetry. Runs until its input has ended, every sample has been posted and
// the map is sent (or --drain-timeout-s passed since the end of input), or until SIGINT/SIGTERM; then
// prints the firmware status JSON (the link's counters and the Mega's last status) as one line on stdout.
// Exit status 0; 2 on a usage error; 3 when samples were still buffered at the end; 4 when --map was
// given and the service did not store the map.
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <string>

#include "board_host.h"
#include "example_map.h"
#include "map_upload.h"
#include "telemetry_link.h"

namespace {

volatile sig_atomic_t g_stop = 0;

void on_signal(int) { g_stop = 1; }

const char kUsage[] =
    "usage: abhsmc_esp32_host --port PORT [--host HOST] [--robot ID] [--api rest|firebase] [--batch N]\n"
    "         [--batch-wait-ms MS] [--buffer N] [--backoff-min-ms MS] [--backoff-max-ms MS]\n"
    "         [--status-period-ms MS] [--drain-timeout-s S] [--input FILE] [--map example]\n"
    "         [--clock-start-ms MS]\n"
    "  reads I2C transactions (one length byte, then the bytes) from stdin or FILE;\n"
    "  --map example: send the sketch's map (example_map.h) to PUT /api/robots/<id>/map at start-up;\n"
    "  --clock-start-ms: the board's millis() at start (default 0), e.g. 4294962296 to cross its wrap;\n"
    "  the ingest token is taken from the environment variable ABHSMC_INGEST_TOKEN\n";

[[noreturn]] void usage_error(const char *what, const char *value) {
  fprintf(stderr, "abhsmc_esp32_host: %s%s%s\n%s", what, value ? ": " : "", value ? value : "", kUsage);
  exit(2);
}

unsigned long number(const char *opt, const char *text, unsigned long lo, unsigned long hi) {
  char *end = nullptr;
  errno = 0;
  unsigned long v = strtoul(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0' || v < lo || v > hi) {
    char msg[160];
    snprintf(msg, sizeof msg, "%s wants a whole number in %lu..%lu, got", opt, lo, hi);
    usage_error(msg, text);
  }
  return v;
}

}  // namespace

int main(int argc, char **argv) {
  abhsmc::LinkConfig cfg;
  std::string host = "127.0.0.1", input;
  bool send_map = false;
  unsigned long port = 0, drain_timeout_s = 30;
  uint32_t clock_start_ms = 0;
  for (int i = 1; i < argc; i++) {
    const char *opt = argv[i];
    if (strcmp(opt, "-h") == 0 || strcmp(opt, "--help") == 0) {
      fputs(kUsage, stdout);
      return 0;
    }
    if (i + 1 >= argc) {
      usage_error("missing value after", opt);
    }
    const char *val = argv[++i];
    if (strcmp(opt, "--host") == 0) {
      host = val;
    } else if (strcmp(opt, "--port") == 0) {
      port = number(opt, val, 1, 65535);
    } else if (strcmp(opt, "--robot") == 0) {
      cfg.robot_id = val;
    } else if (strcmp(opt, "--api") == 0) {
      if (strcmp(val, "rest") == 0) {
        cfg.api = abhsmc::Api::Rest;
      } else if (strcmp(val, "firebase") == 0) {
        cfg.api = abhsmc::Api::Firebase;
      } else {
        usage_error("--api is 'rest' or 'firebase', got", val);
      }
    } else if (strcmp(opt, "--batch") == 0) {
      cfg.batch_max = (uint16_t)number(opt, val, 1, ABHSMC_LINK_BATCH_MAX);
    } else if (strcmp(opt, "--batch-wait-ms") == 0) {
      cfg.batch_wait_ms = (uint32_t)number(opt, val, 0, 600000);
    } else if (strcmp(opt, "--buffer") == 0) {
      cfg.buffer_samples = (uint16_t)number(opt, val, 1, ABHSMC_LINK_BUFFER_SAMPLES);
    } else if (strcmp(opt, "--backoff-min-ms") == 0) {
      cfg.backoff_min_ms = (uint32_t)number(opt, val, 1, 600000);
    } else if (strcmp(opt, "--backoff-max-ms") == 0) {
      cfg.backoff_max_ms = (uint32_t)number(opt, val, 1, 600000);
    } else if (strcmp(opt, "--status-period-ms") == 0) {
      cfg.status_period_ms = (uint32_t)number(opt, val, 0, 600000);
    } else if (strcmp(opt, "--drain-timeout-s") == 0) {
      drain_timeout_s = number(opt, val, 0, 86400);
    } else if (strcmp(opt, "--clock-start-ms") == 0) {
      clock_start_ms = (uint32_t)number(opt, val, 0, 4294967295ul);
    } else if (strcmp(opt, "--input") == 0) {
      input = val;
    } else if (strcmp(opt, "--map") == 0) {
      if (strcmp(val, "example") != 0) {
        usage_error("--map takes 'example' (the sketch's map, example_map.h), got", val);
      }
      send_map = true;
    } else {
      usage_error("unknown option", opt);
    }
  }
  if (port == 0) {
    usage_error("--port is required (the port of `abhsmc serve`)", nullptr);
  }
  const char *token = getenv("ABHSMC_INGEST_TOKEN");
  if (token == nullptr || token[0] == '\0') {
    usage_error("set ABHSMC_INGEST_TOKEN to the service's ingest token", nullptr);
  }
  cfg.token = token;
  if (const char *problem = abhsmc::link_config_problem(cfg)) {
    usage_error(problem, nullptr);
  }
  int fd = 0;
  if (!input.empty()) {
    fd = open(input.c_str(), O_RDONLY);
    if (fd < 0) {
      fprintf(stderr, "abhsmc_esp32_host: cannot open --input %s: %s\n", input.c_str(), strerror(errno));
      return 2;
    }
  }
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  signal(SIGPIPE, SIG_IGN);

  abhsmc::HostBoard board(host, (uint16_t)port, fd, clock_start_ms);
  static abhsmc::TelemetryLink link(board, cfg);  // static: the FIFO is large for a stack
  static abhsmc::MapUpload map_upload(board, cfg.robot_id, cfg.token, abhsmc::kExampleMap, cfg.backoff_min_ms,
                                      cfg.backoff_max_ms);
  link.begin();
  bool ended = false;
  uint32_t ended_ms = 0;
  while (!g_stop) {
    if (send_map) {
      map_upload.poll();
    }
    link.poll();
    if (board.input_done()) {
      if (!ended) {
        ended = true;
        ended_ms = board.millis();
      } else if ((link.idle() && (!send_map || map_upload.done())) ||
                 board.millis() - ended_ms >= drain_timeout_s * 1000u) {
        link.poll();
        break;
      }
    }
    usleep(2000);
  }
  if (cfg.status_period_ms != 0) {
    link.post_status_now();  // the final counters, for whoever reads the firmware node
  }
  char out[2048];
  size_t n = link.status_json(out, sizeof out);
  fwrite(out, 1, n, stdout);
  fputc('\n', stdout);
  fflush(stdout);
  if (link.buffered() != 0) {
    return 3;
  }
  return send_map && !map_upload.stored() ? 4 : 0;
}
