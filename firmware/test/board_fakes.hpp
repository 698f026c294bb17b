// What the board-level tests run an app on: a storage in RAM, the frames taken out of
// a transmit queue, and requests fed in as the host would send them.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/frame.hpp"
#include "storage/storage.hpp"

namespace board_fakes {

class RamStorage final : public tilde::Storage {
 public:
  static constexpr uint16_t kSize = 512;
  uint8_t mem[kSize];
  RamStorage() { erase(); }
  void erase() {
    for (uint8_t& b : mem) {
      b = 0xFF;
    }
  }
  bool read(uint16_t addr, uint8_t* data, size_t n) override {
    if (addr + n > kSize) {
      return false;
    }
    for (size_t i = 0; i < n; ++i) {
      data[i] = mem[addr + i];
    }
    return true;
  }
  bool write(uint16_t addr, const uint8_t* data, size_t n) override {
    if (addr + n > kSize) {
      return false;
    }
    for (size_t i = 0; i < n; ++i) {
      mem[addr + i] = data[i];
    }
    return true;
  }
};

// Frames taken out of a transmit queue, decoded.
struct Captured {
  static constexpr size_t kMax = 6;  // enough for every case; RAM is tight on the AVR
  uint8_t id[kMax];
  uint8_t payload[kMax][tilde::proto::kMaxPayload];
  size_t len[kMax];
  size_t n = 0;
};

template <typename Q>
void drain(Q& q, Captured& out) {
  tilde::proto::StreamDecoder d;
  out.n = 0;
  while (!q.empty()) {
    const uint8_t* p = nullptr;
    const size_t n = q.peek(p);
    size_t off = 0;
    while (off < n) {
      tilde::proto::FrameView f;
      bool got = false;
      off += d.feed(p + off, n - off, f, got);
      if (got && out.n < Captured::kMax) {
        out.id[out.n] = f.id;
        for (size_t i = 0; i < f.len; ++i) {
          out.payload[out.n][i] = f.payload[i];
        }
        out.len[out.n] = f.len;
        ++out.n;
      }
    }
    q.consume(n);
  }
}

// A message from the host, as one frame into the app's host port.
template <typename App, typename M>
void send(App& app, const M& m, uint16_t seq = 1) {
  uint8_t wire[tilde::proto::kMaxWireFrame];
  const size_t n = tilde::proto::encode_message(m, seq, wire, sizeof wire);
  app.on_host_bytes(wire, n, 1000);
}

}  // namespace board_fakes
