// Transmit queue for one serial port. Frames go in whole or not at all: a full
// queue drops the frame and counts it, so the caller never blocks. The board
// drains it into its UART as space allows (HardwareSerial::availableForWrite).
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {

template <uint16_t N>
class TxQueue {
  static_assert(N >= 2U && N <= 32768U && (N & (N - 1U)) == 0U, "N must be a power of two <= 32768");

 public:
  // Queues n bytes; false (and one dropped frame counted) if they do not all fit.
  bool push(const uint8_t* data, size_t n) {
    if (n > free_space()) {
      ++dropped_;
      return false;
    }
    for (size_t i = 0; i < n; ++i) {
      buf_[static_cast<uint16_t>(head_ + i) & (N - 1U)] = data[i];
    }
    head_ = static_cast<uint16_t>(head_ + n);
    ++frames_;
    return true;
  }

  size_t size() const { return static_cast<uint16_t>(head_ - tail_); }
  size_t free_space() const { return N - size(); }
  bool empty() const { return head_ == tail_; }

  // The longest run of queued bytes that is contiguous in memory.
  size_t peek(const uint8_t*& p) const {
    const uint16_t t = tail_ & (N - 1U);
    const size_t to_end = N - t;
    const size_t n = size();
    p = buf_ + t;
    return n < to_end ? n : to_end;
  }
  void consume(size_t n) { tail_ = static_cast<uint16_t>(tail_ + n); }

  uint32_t frames() const { return frames_; }
  uint32_t dropped() const { return dropped_; }

 private:
  uint8_t buf_[N] = {};
  uint16_t head_ = 0;
  uint16_t tail_ = 0;
  uint32_t frames_ = 0;
  uint32_t dropped_ = 0;
};

}  // namespace tilde
