// board_esp32.cpp - see board_esp32.h. Compiled only by the ESP32 toolchain.
#if defined(ARDUINO_ARCH_ESP32)

#include "board_esp32.h"

#include <Wire.h>

namespace abhsmc {

namespace {

I2cReceiveFn g_fn = nullptr;
void *g_ctx = nullptr;

// Wire calls this in its slave thread after the master's STOP, with the transaction's byte count.
void on_receive(int n) {
  uint8_t buf[64];
  size_t len = 0;
  while (Wire.available() > 0) {
    int b = Wire.read();
    if (len < sizeof buf) {
      buf[len++] = (uint8_t)b;  // longer than any frame: refused as bad by its length
    }
  }
  (void)n;
  if (g_fn != nullptr) {
    g_fn(g_ctx, buf, len);
  }
}

}  // namespace

bool Esp32Board::i2c_slave_begin(uint8_t address, I2cReceiveFn fn, void *ctx) {
  g_fn = fn;
  g_ctx = ctx;
  Wire.onReceive(on_receive);
  return Wire.begin(address, sda_, scl_, 0);  // slave: the Mega's clock (100 or 400 kHz)
}

int Esp32Board::http(const char *method, const char *target, const HttpHeader *headers, size_t n_headers,
                     const char *body, size_t body_len, char *reply, size_t reply_cap) {
  if (reply_cap > 0) {
    reply[0] = '\0';
  }
  http_.setReuse(true);          // keep-alive between posts
  http_.setConnectTimeout(1000); // a dead service must not hold loop() long: frames queue meanwhile
  http_.setTimeout(2000);
  if (!http_.begin(client_, host_, port_, target)) {
    return -1;
  }
  for (size_t i = 0; i < n_headers; i++) {
    http_.addHeader(headers[i].name, headers[i].value);
  }
  int status = http_.sendRequest(method, (uint8_t *)body, body_len);  // < 0: HTTPC_ERROR_*
  if (status > 0 && reply_cap > 1) {
    String s = http_.getString();
    strncpy(reply, s.c_str(), reply_cap - 1);
    reply[reply_cap - 1] = '\0';
  }
  http_.end();
  return status > 0 ? status : (status == 0 ? -1 : status);
}

}  // namespace abhsmc

#endif  // ARDUINO_ARCH_ESP32
