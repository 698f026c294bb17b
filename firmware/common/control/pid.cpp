#include "control/pid.hpp"

namespace tilde {
namespace control {
namespace {

int32_t clamp32(int64_t v, int32_t lo, int32_t hi) {
  return v < lo ? lo : (v > hi ? hi : static_cast<int32_t>(v));
}

}  // namespace

void Pid::configure(const PidGains& g, uint16_t rate_hz) {
  const int32_t rate = rate_hz == 0U ? 1 : static_cast<int32_t>(rate_hz);
  max_ = static_cast<int16_t>(g.max_effort > 1000U ? 1000U : g.max_effort);
  deadband_ = static_cast<int16_t>(g.deadband_um > 20000U ? 20000U : g.deadband_um);
  max_q16_ = static_cast<int32_t>(max_) * 65536;
  // P and D are clipped at three times the limit: beyond that, whatever the other two
  // terms add (each within +-max), the output saturates the same way, so clipping
  // changes nothing but keeps every product and the sum within int32.
  clip_q16_ = 3 * max_q16_;
  // P: effort = e * kp / 1000.
  p_q16_ = clamp32((static_cast<int64_t>(g.kp) * 65536 + 500) / 1000, 0, INT32_MAX);
  p_sat_um_ = p_q16_ > 0 ? clamp32(static_cast<int64_t>(clip_q16_) / p_q16_ + 1, 0, 40000) : 40000;
  // I: effort += e * ki / (1000 * rate) per step.
  i_q16_ = clamp32((static_cast<int64_t>(g.ki) * 65536 + 500L * rate) / (1000L * rate), 0, 65536);
  // D: effort = -(dx per step) * rate * kd / 1e6.
  d_q16_ = clamp32((static_cast<int64_t>(g.kd) * rate * 65536 + 500000) / 1000000, 0, INT32_MAX);
  d_sat_um_ = d_q16_ > 0 ? clamp32(static_cast<int64_t>(clip_q16_) / d_q16_ + 1, 0, 40000) : 40000;
  if (integ_q16_ > max_q16_) {
    integ_q16_ = max_q16_;
  } else if (integ_q16_ < -max_q16_) {
    integ_q16_ = -max_q16_;
  }
}

void Pid::reset(int16_t position_um) {
  integ_q16_ = 0;
  prev_pos_ = position_um;
}

int16_t Pid::step(int16_t target_um, int16_t position_um) {
  int32_t e = static_cast<int32_t>(target_um) - position_um;
  const int32_t ae = e < 0 ? -e : e;
  if (ae <= deadband_) {
    e = 0;
  }
  // P, clipped early so the product stays within int32.
  int32_t p = 0;
  if (ae >= p_sat_um_ && e != 0) {
    p = e > 0 ? clip_q16_ : -clip_q16_;
  } else {
    p = e * p_q16_;
  }
  // D on measurement: opposes motion, ignores target steps.
  const int32_t dx = static_cast<int32_t>(position_um) - prev_pos_;
  prev_pos_ = position_um;
  const int32_t adx = dx < 0 ? -dx : dx;
  int32_t d = 0;
  if (adx >= d_sat_um_ && dx != 0) {
    d = dx > 0 ? -clip_q16_ : clip_q16_;
  } else {
    d = -dx * d_q16_;
  }
  // Anti-windup: integrate only while the output is not pushed further into its limit.
  int32_t integ = integ_q16_ + e * i_q16_;
  if (integ > max_q16_) {
    integ = max_q16_;
  } else if (integ < -max_q16_) {
    integ = -max_q16_;
  }
  const int32_t trial = p + d + integ;
  if (!((trial > max_q16_ && e > 0) || (trial < -max_q16_ && e < 0))) {
    integ_q16_ = integ;
  }
  int32_t u = (p + d + integ_q16_ + 32768) >> 16;  // rounded to the nearest permille
  if (u > max_) {
    u = max_;
  } else if (u < -max_) {
    u = -max_;
  }
  return static_cast<int16_t>(u);
}

}  // namespace control
}  // namespace tilde
