// One direction of a UART in simulated time: bytes go on the wire one frame after
// another (10 bits per byte, 8N1) and arrive at their stop bit. The virtual DeltaHand
// uses it for the twin link (Serial1, proto::kTwinBaud), both ways.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <deque>

namespace tilde {
namespace sim {

class UartWire {
 public:
  struct Byte {
    uint64_t stop_ns;
    uint8_t value;
  };

  explicit UartWire(uint32_t baud, uint32_t bits_per_frame = 10U)
      : frame_ns_((static_cast<uint64_t>(bits_per_frame) * 1000000000ULL + baud / 2U) / baud) {}

  // n bytes handed to the transmitter at t_ns: the first starts when the wire is free
  // (at t_ns, or after the previous byte's stop bit), the others follow back to back.
  void send(const uint8_t* data, size_t n, uint64_t t_ns) {
    for (size_t i = 0; i < n; ++i) {
      const uint64_t start = last_stop_ns_ > t_ns ? last_stop_ns_ : t_ns;
      last_stop_ns_ = start + frame_ns_;
      q_.push_back(Byte{last_stop_ns_, data[i]});
    }
  }

  // Calls f(byte) for every byte whose stop bit is at or before t_ns, in order.
  template <typename F>
  void deliver(uint64_t t_ns, F&& f) {
    while (!q_.empty() && q_.front().stop_ns <= t_ns) {
      const Byte b = q_.front();
      q_.pop_front();
      f(b);
    }
  }

  // Bytes on the wire or waiting for it.
  size_t queued() const { return q_.size(); }
  // Stop bit of the next byte to arrive (only when queued() > 0).
  uint64_t next_stop_ns() const { return q_.front().stop_ns; }
  uint64_t frame_ns() const { return frame_ns_; }
  void clear() { q_.clear(); }

 private:
  uint64_t frame_ns_;
  uint64_t last_stop_ns_ = 0;
  std::deque<Byte> q_;
};

}  // namespace sim
}  // namespace tilde
