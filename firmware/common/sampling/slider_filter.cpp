#include "sampling/slider_filter.hpp"

namespace tilde {

void SliderFilter::configure(uint16_t cutoff_hz, uint16_t sample_hz, uint8_t deadband_counts) {
  band_q5_ = static_cast<int16_t>(static_cast<int16_t>(deadband_counts) * 32 + 16);
  if (cutoff_hz == 0U || sample_hz == 0U) {
    alpha_q8_ = 256;
    return;
  }
  // w in Q16 = 2*pi*fc/fs * 65536 (411775 = 2*pi*65536); alpha = w/(1+w) in Q8, rounded.
  const uint32_t w = static_cast<uint32_t>((static_cast<uint64_t>(411775UL) * cutoff_hz) / sample_hz);
  const uint32_t a = static_cast<uint32_t>(((static_cast<uint64_t>(w) << 8U) + (65536UL + w) / 2U) / (65536UL + w));
  alpha_q8_ = static_cast<int16_t>(a < 1U ? 1U : (a > 256U ? 256U : a));
}

uint16_t SliderFilter::update(uint16_t raw) {
  if (raw > 1023U) {
    raw = 1023U;  // a 10-bit reading; anything larger would overflow the fixed point
  }
  const int16_t x = static_cast<int16_t>(raw << 5U);  // 10-bit raw: at most 32736
  if (!primed_) {
    primed_ = true;
    y_q5_ = x;
    out_q5_ = x;
    out_ = raw;
    return out_;
  }
  int16_t y = y_q5_;
  if (x == y) {
    return out_;  // settled on a still slider: the common case, and the cheap one
  }
  const int16_t d = static_cast<int16_t>(x - y);
  if (alpha_q8_ == 256) {
    y = x;
  } else if (d > 0) {
    // Rounded away from y, so the filter reaches its input instead of stalling below it.
    y = static_cast<int16_t>(y + static_cast<int16_t>((static_cast<int32_t>(d) * alpha_q8_ + 255) >> 8));
  } else if (d < 0) {
    y = static_cast<int16_t>(y - static_cast<int16_t>((static_cast<int32_t>(-d) * alpha_q8_ + 255) >> 8));
  }
  y_q5_ = y;
  // Move only when the filtered value leaves the band of +-(deadband + 1/2) counts.
  const int16_t dist = y > out_q5_ ? static_cast<int16_t>(y - out_q5_) : static_cast<int16_t>(out_q5_ - y);
  if (dist > band_q5_) {
    out_ = static_cast<uint16_t>((y + 16) >> 5);
    out_q5_ = static_cast<int16_t>(out_ << 5U);
  }
  return out_;
}

}  // namespace tilde
