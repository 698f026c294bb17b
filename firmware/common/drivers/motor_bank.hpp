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

  // Sets the three chips up at once (boot), every motor coasting. Returns the boards
  // not set up (bit per board), 0 when all are; those are retried as below. Until
  // begin(), every board counts as down.
  uint8_t begin(uint16_t pwm_hz);

  void write(const control::MotorCommand& cmd) override;
  // One transaction: an all-off write due, a setup step, a health check, or changed
  // LED registers of a board that is up (boards in turn).
  bool flush_step() override;
  bool flush_pending() const override;
  // A check waits while held, at most kCheckSteps writes (then it goes anyway: a loop
  // with no idle time still checks its boards).
  void hold_checks(bool held) override { held_ = held; }
  uint8_t boards_down() const override;
  // I2C address + 256 * MODE1 read back (0 if none) + 65536 * I2C status (0 if it answered).
  int32_t board_fault(uint8_t board) const override;

  // A board is lost on any failed transaction, or when its MODE1 reads otherwise than
  // the setup left it (a power-on reset reads 0x11). Then, until it is set up again,
  // every motor of the hand is off (a finger's three actuators sit on different
  // boards): an all-off write to each board still up, coasting commands whatever is
  // written. The lost board gets its setup sequence, one transaction per write() (per
  // control step); a sequence that fails is retried kRetrySteps writes later, so an
  // absent board costs one NACK per retry.
  static constexpr uint8_t kRetrySteps = 25;  // 100 ms at 250 Hz
  // The health check: one board's MODE1 (a 1-byte read) every kCheckSteps writes,
  // boards that are up in turn: each board every 12 control steps (48 ms at 250 Hz).
  static constexpr uint8_t kCheckSteps = 4;

  bool board_up(uint8_t board) const { return state_[board].phase == Phase::UP; }
  bool check_allowed() const { return !held_ || check_waited_ >= kCheckSteps; }
  // Times the board was lost (a failed begin() counts), for tests and traces.
  uint16_t losses(uint8_t board) const { return state_[board].losses; }
  // The duty and direction last written for joint j (for tests).
  uint16_t duty(uint8_t joint) const { return duty_[joint]; }
  int8_t direction(uint8_t joint) const { return dir_[joint]; }

  Pca9685& board(uint8_t i) { return boards_[i]; }

 private:
  enum class Phase : uint8_t {
    UP,     // set up and checked: takes LED writes
    SETUP,  // its setup sequence is under way
    WAIT,   // a setup failed: the next starts when `wait` runs out
  };
  struct BoardState {
    Phase phase;
    uint8_t wait;      // writes left before the next setup (WAIT); 0: none before begin()
    bool step_due;     // SETUP: this write's setup transaction is still to go
    bool check_due;    // UP: a MODE1 read is due
    bool cut;          // an all-off write is due (mode IDLE or ESTOP, a board lost)
    uint8_t fault_mode1;
    hal::I2cStatus fault_status;
    uint16_t losses;
  };

  void apply(uint8_t joint, int16_t effort);
  void lose(uint8_t board, hal::I2cStatus st, uint8_t mode1);
  void failed_setup(uint8_t board);

  Pca9685 boards_[kMotorBoards];
  MotorPort map_[kMotors];
  BoardState state_[kMotorBoards];
  uint16_t duty_[kMotors] = {};
  int8_t dir_[kMotors] = {};
  uint16_t pwm_hz_ = 0;
  uint8_t next_board_ = 0;
  uint8_t next_check_ = 0;
  uint8_t check_count_ = 0;
  uint8_t check_waited_ = 0;  // writes a due check has waited
  bool held_ = false;
  bool was_cut_ = true;
};

}  // namespace drivers
}  // namespace tilde
