// Per-slider conditioning: a first-order low-pass (fixed point, 1/64 count) and a
// hysteresis deadband against jitter. All 16x16->32 multiplies, cheap on the AVR.
#pragma once

#include <stdint.h>

namespace tilde {

class SliderFilter {
 public:
  // cutoff_hz 0 disables the low-pass. The coefficient is w/(1+w), w = 2*pi*fc/fs,
  // the backward-Euler discretisation of RC = 1/(2*pi*fc); exact enough for fc << fs.
  void configure(uint16_t cutoff_hz, uint16_t sample_hz, uint8_t deadband_counts);
  // Feeds one raw reading (counts) and returns the conditioned value (counts).
  uint16_t update(uint16_t raw);
  uint16_t value() const { return out_; }
  uint16_t alpha_q16() const { return alpha_q16_; }

 private:
  uint16_t y_q6_ = 0;       // filtered value, counts * 64
  uint16_t out_ = 0;        // last output, counts
  uint16_t alpha_q16_ = 0;  // 65535 = pass-through
  uint8_t deadband_ = 0;
  bool primed_ = false;
};

}  // namespace tilde
