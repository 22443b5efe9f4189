// board_host.cpp - see board_host.h.
#include "board_host.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

namespace abhsmc {

namespace {

uint64_t monotonic_ms() {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (uint64_t)ts.tv_sec * 1000u + (uint64_t)ts.tv_nsec / 1000000u;
}

// read exactly n bytes; false on EOF or error
bool read_full(int fd, uint8_t *buf, size_t n) {
  size_t got = 0;
  while (got < n) {
    ssize_t r = read(fd, buf + got, n - got);
    if (r < 0 && errno == EINTR) {
      continue;
    }
    if (r <= 0) {
      return false;
    }
    got += (size_t)r;
  }
  return true;
}

bool write_full(int fd, const char *buf, size_t n) {
  size_t sent = 0;
  while (sent < n) {
    ssize_t r = send(fd, buf + sent, n - sent, MSG_NOSIGNAL);
    if (r < 0 && errno == EINTR) {
      continue;
    }
    if (r <= 0) {
      return false;
    }
    sent += (size_t)r;
  }
  return true;
}

}  // namespace

HostBoard::HostBoard(const std::string &host, uint16_t port, int input_fd, uint32_t clock_start_ms)
    : host_(host), port_(port), input_fd_(input_fd), input_done_(false), start_ms_(monotonic_ms()),
      clock_start_ms_(clock_start_ms) {}

HostBoard::~HostBoard() {
  if (reader_.joinable()) {
    reader_.detach();  // blocked in read(); the process is ending
  }
}

uint32_t HostBoard::millis() { return (uint32_t)(clock_start_ms_ + (monotonic_ms() - start_ms_)); }

bool HostBoard::i2c_slave_begin(uint8_t address, I2cReceiveFn fn, void *ctx) {
  (void)address;  // the input carries only the transactions addressed to us
  reader_ = std::thread(&HostBoard::read_input, this, fn, ctx);
  return true;
}

void HostBoard::read_input(I2cReceiveFn fn, void *ctx) {
  uint8_t len = 0;
  uint8_t buf[256];
  while (read_full(input_fd_, &len, 1) && read_full(input_fd_, buf, len)) {
    fn(ctx, buf, len);
  }
  input_done_.store(true);
}

int HostBoard::http(const char *method, const char *target, const HttpHeader *headers, size_t n_headers,
                    const char *body, size_t body_len, char *reply, size_t reply_cap) {
  if (reply_cap > 0) {
    reply[0] = '\0';
  }
  struct addrinfo hints;
  memset(&hints, 0, sizeof hints);
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  char port[8];
  snprintf(port, sizeof port, "%u", (unsigned)port_);
  struct addrinfo *ai = nullptr;
  if (getaddrinfo(host_.c_str(), port, &hints, &ai) != 0 || ai == nullptr) {
    return -1;
  }
  int fd = socket(ai->ai_family, ai->ai_socktype, ai->ai_protocol);
  if (fd < 0) {
    freeaddrinfo(ai);
    return -1;
  }
  struct timeval tv = {3, 0};  // connect, send and receive time-out, as HTTPClient's
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  int rc = connect(fd, ai->ai_addr, ai->ai_addrlen);
  freeaddrinfo(ai);
  if (rc != 0) {
    close(fd);
    return -2;
  }
  std::string req;
  req.reserve(512 + body_len);
  req += method;
  req += " ";
  req += target;
  req += " HTTP/1.1\r\nHost: " + host_ + ":" + port + "\r\nConnection: close\r\nContent-Length: " +
         std::to_string(body_len) + "\r\n";
  for (size_t i = 0; i < n_headers; i++) {
    req += headers[i].name;
    req += ": ";
    req += headers[i].value;
    req += "\r\n";
  }
  req += "\r\n";
  req.append(body, body_len);
  if (!write_full(fd, req.data(), req.size())) {
    close(fd);
    return -3;
  }
  std::string resp;
  char chunk[4096];
  for (;;) {
    ssize_t r = recv(fd, chunk, sizeof chunk, 0);
    if (r < 0 && errno == EINTR) {
      continue;
    }
    if (r <= 0) {
      break;
    }
    resp.append(chunk, (size_t)r);
    if (resp.size() > (1u << 20)) {
      break;
    }
  }
  close(fd);
  int status = 0;
  if (resp.compare(0, 9, "HTTP/1.1 ") != 0 || sscanf(resp.c_str() + 9, "%3d", &status) != 1) {
    return -4;  // no (complete) answer: a time-out or a closed connection
  }
  size_t body_at = resp.find("\r\n\r\n");
  if (body_at != std::string::npos && reply_cap > 0) {
    std::string b = resp.substr(body_at + 4, reply_cap - 1);
    memcpy(reply, b.data(), b.size());
    reply[b.size()] = '\0';
  }
  return status;
}

void HostBoard::log(const char *line) {
  fprintf(stderr, "[esp32 %8.3f s] %s\n", millis() / 1000.0, line);
  fflush(stderr);
}

}  // namespace abhsmc
