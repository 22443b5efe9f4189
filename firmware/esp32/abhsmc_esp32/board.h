// board.h - what the ESP32 telemetry link needs from the board, and nothing more.
//
// Two implementations: board_esp32.cpp (the Arduino-ESP32 core: Wire slave, WiFi, HTTPClient) for the
// real board, and ../host/board_host.cpp (POSIX: frames from stdin, HTTP/1.1 over a socket) for the
// host build the tests run against a live service.
#ifndef ABHSMC_ESP32_BOARD_H
#define ABHSMC_ESP32_BOARD_H

#include <stddef.h>
#include <stdint.h>

namespace abhsmc {

struct HttpHeader {
  const char *name;
  const char *value;
};

// Called with the bytes of one I2C write transaction (START ... STOP) addressed to this slave. On the
// ESP32 it runs in the Wire library's own FreeRTOS thread, not in loop(): keep it short (TelemetryLink only copies).
typedef void (*I2cReceiveFn)(void *ctx, const uint8_t *data, size_t len);

class Board {
 public:
  virtual ~Board() {}
  // Milliseconds since start (wraps after 49.7 days; the link compares differences only).
  virtual uint32_t millis() = 0;
  // Whether the network is up (WiFi associated with an address); the link does not post while it is not.
  virtual bool wifi_connected() = 0;
  // Become I2C slave at the 7-bit `address`; `fn(ctx, bytes, len)` for every transaction received.
  virtual bool i2c_slave_begin(uint8_t address, I2cReceiveFn fn, void *ctx) = 0;
  // One HTTP request to the configured service: `method` ("POST", "PUT"), `target` (path and query),
  // the headers, the body. Returns the HTTP status, or a value <= 0 when no answer came (no network,
  // connection refused, time-out). Up to `reply_cap - 1` bytes of the response body go to `reply`,
  // NUL-terminated (for the log).
  virtual int http(const char *method, const char *target, const HttpHeader *headers, size_t n_headers,
                   const char *body, size_t body_len, char *reply, size_t reply_cap) = 0;
  // One line for the operator (serial console, stderr).
  virtual void log(const char *line) = 0;
};

}  // namespace abhsmc

#endif  // ABHSMC_ESP32_BOARD_H
