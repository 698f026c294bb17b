// Per-slider conditioning: a first-order low-pass and a hysteresis deadband against
// jitter. Fixed point (1/32 count, 16-bit signed state) so that one update is one
// 16x16 multiply on the AVR, where twelve of them run every scan.
#pragma once

#include <stdint.h>

namespace tilde {

class SliderFilter {
 public:
  // cutoff_hz 0 disables the low-pass. The coefficient is w/(1+w), w = 2*pi*fc/fs
  // (backward Euler of RC = 1/(2*pi*fc)), in 1/256 steps: at 1 kHz scans 40 Hz is
  // 51/256. The smallest step, 1/256, is about fs/1600 (0.6 Hz at 1 kHz).
  void configure(uint16_t cutoff_hz, uint16_t sample_hz, uint8_t deadband_counts);
  // Feeds one raw reading (10-bit counts) and returns the conditioned value (counts).
  uint16_t update(uint16_t raw);
  uint16_t value() const { return out_; }
  int16_t alpha_q8() const { return alpha_q8_; }

 private:
  int16_t y_q5_ = 0;        // filtered value, counts * 32
  int16_t out_q5_ = 0;      // last output * 32
  uint16_t out_ = 0;        // last output, counts
  int16_t alpha_q8_ = 256;  // 256 = pass-through
  int16_t band_q5_ = 16;    // (deadband + 1/2) counts * 32
  bool primed_ = false;
};

}  // namespace tilde
