// board_esp32.h - board.h on the Arduino-ESP32 core (2.x and 3.x): Wire as I2C slave, WiFi, HTTPClient.
#ifndef ABHSMC_ESP32_BOARD_ESP32_H
#define ABHSMC_ESP32_BOARD_ESP32_H

#if defined(ARDUINO_ARCH_ESP32)

#include <Arduino.h>
#include <HTTPClient.h>
#include <WiFi.h>

#include "board.h"

namespace abhsmc {

class Esp32Board : public Board {
 public:
  // `host`, `port`: the machine running `abhsmc serve --host 0.0.0.0`; `sda`, `scl`: the I2C pins.
  Esp32Board(const char *host, uint16_t port, int sda, int scl) : host_(host), port_(port), sda_(sda), scl_(scl) {}
  uint32_t millis() override { return ::millis(); }
  bool wifi_connected() override { return WiFi.status() == WL_CONNECTED; }
  bool i2c_slave_begin(uint8_t address, I2cReceiveFn fn, void *ctx) override;
  int http(const char *method, const char *target, const HttpHeader *headers, size_t n_headers, const char *body,
           size_t body_len, char *reply, size_t reply_cap) override;
  void log(const char *line) override { Serial.println(line); }

 private:
  const char *host_;
  uint16_t port_;
  int sda_, scl_;
  WiFiClient client_;
  HTTPClient http_;
};

}  // namespace abhsmc

#endif  // ARDUINO_ARCH_ESP32
#endif  // ABHSMC_ESP32_BOARD_ESP32_H
