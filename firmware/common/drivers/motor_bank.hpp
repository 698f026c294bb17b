// The hand's 12 DC motors on three Adafruit DC Motor FeatherWings (PCA9685 driving
// TB6612 H-bridges, four motors per board). Implements control::MotorOutput: write()
// turns each effort into a direction (IN1/IN2) and a duty (PWM), on the shadow
// registers; flush_step() puts one transaction of the changes on the bus.
//
// Effort > 0 is IN1 high, IN2 low (extend); < 0 the reverse; 0 both low (coast) with
// duty 0. Duty = |effort| * 4096 / 1000, exact at 0 and 1000 (full on).
//
// TB6612 channels on the wing's PCA9685 per motor port (PWM, IN2, IN1):
//   M1 (8, 9, 10)   M2 (13, 12, 11)   M3 (2, 3, 4)   M4 (7, 6, 5)
#pragma once

#include <stdint.h>

#include "control/motor_output.hpp"
#include "drivers/pca9685.hpp"
#include "hal/i2c_bus.hpp"

namespace tilde {
namespace drivers {

constexpr uint8_t kMotorBoards = 3;
constexpr uint8_t kMotors = 12;

// Where joint j's motor is: board index (0..2, into the address list), port 1..4.
struct MotorPort {
  uint8_t board;
  uint8_t port;
};

class MotorBank : public control::MotorOutput {
 public:
  MotorBank(hal::I2cBus& bus, const uint8_t (&addr)[kMotorBoards], const MotorPort (&map)[kMotors]);

  // Configures the three chips, all motors coasting. Returns the first error.
  hal::I2cStatus begin(uint16_t pwm_hz);

  void write(const control::MotorCommand& cmd) override;
  // One transaction on the first board with changes (boards in turn).
  bool flush_step() override;
  bool flush_pending() const override;
  // Joints on a board with kFailLimit or more consecutive failed transactions.
  uint16_t failed_joints() const override;

  // A board whose transaction failed gets no more traffic until the next write() (one
  // retry per control step), so a dead board cannot keep the bus busy with NACKs.
  static constexpr uint8_t kFailLimit = 3;

  // Consecutive failed transactions per board.
  uint8_t board_failures(uint8_t board) const { return failures_[board]; }
  hal::I2cStatus last_error(uint8_t board) const { return last_error_[board]; }
  // The duty and direction last written for joint j (for tests).
  uint16_t duty(uint8_t joint) const { return duty_[joint]; }
  int8_t direction(uint8_t joint) const { return dir_[joint]; }

  Pca9685& board(uint8_t i) { return boards_[i]; }

 private:
  Pca9685 boards_[kMotorBoards];
  MotorPort map_[kMotors];
  uint16_t duty_[kMotors] = {};
  int8_t dir_[kMotors] = {};
  uint8_t failures_[kMotorBoards] = {};
  hal::I2cStatus last_error_[kMotorBoards] = {};
  uint8_t next_board_ = 0;
  bool cut_[kMotorBoards] = {};  // an all-off write is due (mode IDLE or ESTOP)
  bool was_cut_ = true;
  bool held_[kMotorBoards] = {};  // failed since the last write(): skipped by flush
};

}  // namespace drivers
}  // namespace tilde
