// Per-actuator PID in fixed point, in the schema's units: positions and targets in
// um, effort in permille of full PWM, gains KP [permille/mm], KI [permille/(mm*s)],
// KD [permille*s/mm/1000]. Derivative on measurement (no kick on target steps),
// conditional-integration anti-windup, a deadband and an output limit.
//
// All per-step arithmetic is 32-bit multiplies and shifts (no division, no float):
// the Cortex-M0 has neither an FPU nor a divider. Every product is bounded so it
// fits int32, by saturating early where a term would reach the output limit anyway.
#pragma once

#include <stdint.h>

namespace tilde {
namespace control {

struct PidGains {
  int32_t kp;            // permille/mm
  int32_t ki;            // permille/(mm*s)
  int32_t kd;            // permille*s/mm/1000
  uint16_t deadband_um;  // |error| at or below this gives no P and holds I
  uint16_t max_effort;   // permille, 0..1000
};

class Pid {
 public:
  // Precomputes the fixed-point factors for a loop running at rate_hz.
  void configure(const PidGains& g, uint16_t rate_hz);
  // Clears the integrator and takes `position_um` as the previous measurement.
  void reset(int16_t position_um);
  // One step: returns the effort in permille, within +-max_effort.
  int16_t step(int16_t target_um, int16_t position_um);

  int32_t integral_q16() const { return integ_q16_; }
  int16_t max_effort() const { return max_; }

 private:
  int32_t p_q16_ = 0;       // effort per um, Q16
  int32_t p_sat_um_ = 0;    // |error| from which P reaches the clip
  int32_t i_q16_ = 0;       // effort per (um * step), Q16
  int32_t d_q16_ = 0;       // effort per (um/step), Q16
  int32_t d_sat_um_ = 0;    // |motion per step| from which D reaches the clip
  int32_t max_q16_ = 0;
  int32_t clip_q16_ = 0;    // P and D clip here (3 x max): the output saturates anyway
  int32_t integ_q16_ = 0;
  int16_t prev_pos_ = 0;
  int16_t max_ = 0;
  int16_t deadband_ = 0;
};

}  // namespace control
}  // namespace tilde
