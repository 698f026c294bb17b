#include "sampling/slider_filter.hpp"

namespace tilde {

void SliderFilter::configure(uint16_t cutoff_hz, uint16_t sample_hz, uint8_t deadband_counts) {
  deadband_ = deadband_counts;
  if (cutoff_hz == 0U || sample_hz == 0U) {
    alpha_q16_ = 0xFFFFU;
    return;
  }
  // w in Q16 = 2*pi*fc/fs * 65536; 411775 = 2*pi*65536.
  const uint32_t w = static_cast<uint32_t>((static_cast<uint64_t>(411775UL) * cutoff_hz) / sample_hz);
  const uint32_t a = static_cast<uint32_t>((static_cast<uint64_t>(w) << 16U) / (65536UL + w));
  alpha_q16_ = a >= 0xFFFFUL ? static_cast<uint16_t>(0xFFFFU) : static_cast<uint16_t>(a);
}

uint16_t SliderFilter::update(uint16_t raw) {
  const uint16_t x = static_cast<uint16_t>(raw << 6U);  // raw is 10-bit: fits
  if (!primed_) {
    primed_ = true;
    y_q6_ = x;
    out_ = raw;
    return out_;
  }
  if (alpha_q16_ == 0xFFFFU) {
    y_q6_ = x;
  } else if (x >= y_q6_) {
    const uint16_t d = static_cast<uint16_t>(x - y_q6_);
    // Round up so the filter reaches its input instead of stalling a fraction below.
    y_q6_ = static_cast<uint16_t>(y_q6_ + ((static_cast<uint32_t>(d) * alpha_q16_ + 0xFFFFUL) >> 16U));
  } else {
    const uint16_t d = static_cast<uint16_t>(y_q6_ - x);
    y_q6_ = static_cast<uint16_t>(y_q6_ - ((static_cast<uint32_t>(d) * alpha_q16_ + 0xFFFFUL) >> 16U));
  }
  const uint16_t rounded = static_cast<uint16_t>((y_q6_ + 32U) >> 6U);
  const uint16_t out6 = static_cast<uint16_t>(out_ << 6U);
  const uint16_t dist = y_q6_ > out6 ? static_cast<uint16_t>(y_q6_ - out6) : static_cast<uint16_t>(out6 - y_q6_);
  // Move only when the filtered value leaves the band of +-(deadband + 1/2) counts.
  if (dist > static_cast<uint16_t>(static_cast<uint16_t>(deadband_) * 64U + 32U)) {
    out_ = rounded;
  }
  return out_;
}

}  // namespace tilde
