// Transmit queue for one serial port. Frames go in whole or not at all: a full
// queue drops the frame and counts it, so the caller never blocks.
//
// One producer (the main loop: push) and one consumer (the main loop through
// peek/consume, or a UART transmit interrupt through pop) may share it without
// locks: each index has a single writer, and with N <= 256 the indices are single
// bytes, whose stores are atomic even on the AVR. Capacity is N - 1 bytes.
#pragma once

#include <stddef.h>
#include <stdint.h>
#include <string.h>

namespace tilde {

template <bool Small>
struct conditional_index {
  using type = uint16_t;
};
template <>
struct conditional_index<true> {
  using type = uint8_t;
};

template <uint16_t N>
class TxQueue {
  static_assert(N >= 2U && N <= 32768U && (N & (N - 1U)) == 0U, "N must be a power of two <= 32768");
  using Index = typename conditional_index<(N <= 256U)>::type;

 public:
  // Queues n bytes; false (and one dropped frame counted) if they do not all fit.
  bool push(const uint8_t* data, size_t n) {
    if (n > free_space()) {
      ++dropped_;
      return false;
    }
    // At most two block copies: up to the end of the ring, then from its start.
    const size_t h = head_;
    const size_t first = n < N - h ? n : N - h;
    memcpy(buf_ + h, data, first);
    memcpy(buf_, data + first, n - first);
    // Publish only after the bytes are in place (the consumer may be an interrupt).
    __asm__ __volatile__("" ::: "memory");
    head_ = static_cast<Index>((h + n) & (N - 1U));
    ++frames_;
    return true;
  }

  size_t size() const { return (static_cast<size_t>(head_) - tail_) & (N - 1U); }
  size_t free_space() const { return N - 1U - size(); }
  bool empty() const { return head_ == tail_; }

  // The longest run of queued bytes that is contiguous in memory.
  size_t peek(const uint8_t*& p) const {
    const size_t t = tail_;
    const size_t h = head_;
    p = buf_ + t;
    return h >= t ? h - t : N - t;
  }
  // Drops n sent bytes. More than are queued (a port's write() that returned
  // (size_t)-1, say) moves nothing and returns false: the read position never
  // moves back, so no stale byte goes out again.
  bool consume(size_t n) {
    if (n > size()) {
      return false;
    }
    tail_ = static_cast<Index>((tail_ + n) & (N - 1U));
    return true;
  }

  // One byte for a transmit interrupt; call only when !empty().
  uint8_t pop() {
    const Index t = tail_;
    const uint8_t b = buf_[t];
    tail_ = static_cast<Index>((t + 1U) & (N - 1U));
    return b;
  }

  uint32_t frames() const { return frames_; }
  uint32_t dropped() const { return dropped_; }

  // Public, in this order, only so a board's assembly transmit interrupt can address
  // them (the AVR's); everything else goes through the methods above.
  uint8_t buf_[N] = {};
  volatile Index head_ = 0;
  volatile Index tail_ = 0;

 private:
  uint32_t frames_ = 0;
  uint32_t dropped_ = 0;
};

}  // namespace tilde
