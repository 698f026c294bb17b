// The assert at the driver interface: a control::MotorOutput decorator that checks
// every MotorCommand the supervisor writes, independently of the controller's code,
// then forwards it to the real driver (drivers::MotorBank).
//
// Rules, per write (the configuration is the App's, read at each write):
//   1. mode POSITION or TWIN: every joint's target within TARGET_MIN_UM..TARGET_MAX_UM
//      and within 0..20000 um (targets in IDLE and ESTOP carry no effort, see 4, and are
//      not checked);
//   2. consecutive writes in the same mode, POSITION or TWIN: |target - previous| <=
//      SLEW_UM_PER_S / CONTROL_HZ + 2 um (rounding) per joint;
//   3. |effort| <= MAX_EFFORT of the joint (itself <= 1000);
//   4. effort 0 for every joint whose bit in `enabled` is clear, and for every joint
//      in IDLE and ESTOP; the mode must be one the protocol defines;
//   5. effort 0 for every joint while the driver has a motor board down
//      (boards_down() at the write); the slew check restarts after such a write (the
//      supervisor resumes from the measured positions).
// Violations are counted (one per broken rule per joint per write); the first one's
// text is kept, URL-safe and without spaces, e.g.
//   t_1234567us_j3_target_19500_above_max_19000
#pragma once

#include <stdint.h>

#include <string>

#include "control/motor_output.hpp"
#include "deltahand/deltahand_config.hpp"

namespace tilde {
namespace sim {

class MotorChecker final : public control::MotorOutput {
 public:
  using Clock = uint64_t (*)(void* ctx);

  // `now_ns(ctx)` stamps violations.
  MotorChecker(Clock now_ns, void* ctx) : now_ns_(now_ns), ctx_(ctx) {}

  // The driver commands go to and the configuration they are checked against; both
  // change on a power cycle (the firmware is built anew), and the slew check restarts.
  void attach(control::MotorOutput* inner, const deltahand::Config* config);

  void write(const control::MotorCommand& cmd) override;
  bool flush_step() override { return inner_ != nullptr && inner_->flush_step(); }
  bool flush_pending() const override { return inner_ != nullptr && inner_->flush_pending(); }
  uint8_t boards_down() const override { return inner_ != nullptr ? inner_->boards_down() : 0U; }
  int32_t board_fault(uint8_t board) const override { return inner_ != nullptr ? inner_->board_fault(board) : 0; }

  uint64_t commands() const { return commands_; }
  uint64_t violations() const { return violations_; }
  // "none" until the first violation.
  const std::string& first() const { return first_; }
  const control::MotorCommand& last() const { return last_; }

 private:
  void violation(uint8_t joint, const char* what, long value, const char* rel, long limit);

  Clock now_ns_;
  void* ctx_;
  control::MotorOutput* inner_ = nullptr;
  const deltahand::Config* config_ = nullptr;
  control::MotorCommand last_{};
  bool have_last_ = false;
  bool last_down_ = false;
  uint64_t commands_ = 0;
  uint64_t violations_ = 0;
  std::string first_ = "none";
};

}  // namespace sim
}  // namespace tilde
