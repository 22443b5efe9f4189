// board_host.h - board.h on a POSIX host: I2C transactions read from a file descriptor (stdin or a
// pipe) by a thread, as the ESP32's Wire slave thread delivers them; HTTP/1.1 over a TCP socket; stderr log.
//
// Input format, one I2C write transaction per record: one length byte n (0..255), then n bytes.
#ifndef ABHSMC_ESP32_BOARD_HOST_H
#define ABHSMC_ESP32_BOARD_HOST_H

#include <atomic>
#include <string>
#include <thread>

#include "board.h"

namespace abhsmc {

class HostBoard : public Board {
 public:
  // millis() starts at clock_start_ms (a board that has been up for a while: its clock wraps after 49.7 days)
  HostBoard(const std::string &host, uint16_t port, int input_fd, uint32_t clock_start_ms = 0);
  ~HostBoard() override;
  uint32_t millis() override;
  bool wifi_connected() override { return true; }
  bool i2c_slave_begin(uint8_t address, I2cReceiveFn fn, void *ctx) override;
  int http(const char *method, const char *target, const HttpHeader *headers, size_t n_headers, const char *body,
           size_t body_len, char *reply, size_t reply_cap) override;
  void log(const char *line) override;
  // The input ended (EOF or a read error); every transaction before it has been delivered.
  bool input_done() const { return input_done_.load(); }

 private:
  void read_input(I2cReceiveFn fn, void *ctx);

  std::string host_;
  uint16_t port_;
  int input_fd_;
  std::thread reader_;
  std::atomic<bool> input_done_;
  uint64_t start_ms_;
  uint32_t clock_start_ms_;
};

}  // namespace abhsmc

#endif  // ABHSMC_ESP32_BOARD_HOST_H
