// The one interface between the safety supervisor and the motor drivers. Only the
// supervisor calls write(), once per control step (and at once on an estop or a
// fault), so every path to the motors (host, twin, policy) passes its checks.
// The command carries the targets it serves as well as the efforts, so a checker at
// this interface (the virtual DeltaHand has one) can verify limits and slew.
#pragma once

#include <stdint.h>

#include "protocol/messages.gen.hpp"

namespace tilde {
namespace control {

constexpr uint8_t kJoints = static_cast<uint8_t>(proto::kJoints);

struct MotorCommand {
  int16_t effort[kJoints];     // permille of full PWM, -1000..1000; 0 = coast
  int16_t target_um[kJoints];  // the target each effort serves (after limits and slew)
  uint16_t enabled;            // bit per joint; a disabled joint has effort 0
  proto::Mode mode;
};

class MotorOutput {
 public:
  // Takes a command; the driver puts it on the bus through flush_step().
  virtual void write(const MotorCommand& cmd) = 0;
  // Sends at most one bus transaction of what write() changed; false if none was due.
  virtual bool flush_step() = 0;
  // True while registers changed by write() have not all been sent.
  virtual bool flush_pending() const = 0;
  // Motor boards that are not set up (bit per board): lost power, reset, or not
  // answering. While any is, the driver drives nothing and sets it up again; the
  // supervisor reports MOTOR_BOARD_LOST and holds every motor off.
  virtual uint8_t boards_down() const { return 0; }
  // While held (a control cycle is reading its ADCs), optional traffic such as health
  // checks waits for the idle time between cycles, so a full cycle is not made longer.
  virtual void hold_checks(bool held) { (void)held; }
  // MOTOR_BOARD_LOST's detail for a board that went down (see protocol/tilde.yaml).
  virtual int32_t board_fault(uint8_t board) const {
    (void)board;
    return 0;
  }

 protected:
  ~MotorOutput() = default;
};

}  // namespace control
}  // namespace tilde
