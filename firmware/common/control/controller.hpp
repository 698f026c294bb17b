// The control step and the safety supervisor: the one place every path to the motors
// goes through. Host targets, twin targets, mode changes and faults all arrive here;
// only step() and estop() write a MotorCommand, and they apply, per joint:
//   - target limits (TARGET_MIN_UM..TARGET_MAX_UM, themselves within the stroke),
//   - the slew-rate limit on the commanded target,
//   - the mode: IDLE and ESTOP coast every motor, estop at once,
//   - the command watchdog (hold or stop, and a fault, when targets stop coming),
//   - stall detection (saturated effort without motion: that motor off, a fault),
//   - ADC faults (a reading out of range or missing: that motor off, a fault),
//   - a position guard: past a limit, a motor is never driven further outward,
//   - the motor boards: while one is not set up, every motor off.
// PID (control/pid.hpp) runs between the slew limit and the guard.
#pragma once

#include <stdint.h>

#include "control/motor_output.hpp"
#include "control/pid.hpp"
#include "protocol/messages.gen.hpp"

namespace tilde {
namespace control {

struct ControllerConfig {
  PidGains gains[kJoints];
  uint16_t kff[kJoints];  // permille per mm/s of target velocity
  int16_t min_um[kJoints];
  int16_t max_um[kJoints];
  int32_t slew_um_per_s;
  uint16_t rate_hz;
  uint16_t watchdog_ms;
  bool watchdog_stop;  // false: hold the last target
  uint16_t stall_ms;
  uint16_t stall_effort;
  uint16_t stall_motion_um;
};

struct FaultEvent {
  proto::FaultCode code;
  uint8_t joint;  // 255 for none
  int32_t detail;
};

// Steps in a row without a reading before a joint's ADC counts as not answering.
constexpr uint8_t kAdcMissSteps = 3;
// Readings beyond the stroke by more than this are out of range (open wiper, broken wire).
constexpr int16_t kRangeMarginUm = 1500;
constexpr int16_t kStrokeUm = 20000;
constexpr uint8_t kNoJoint = 255;

class Controller {
 public:
  Controller();

  // Takes new gains, limits and times; state (mode, targets, faults) is kept. The
  // caller only changes limits in IDLE (see DeltaHand App), so targets stay within them.
  void configure(const ControllerConfig& c);
  // Back to power-on: IDLE, no faults, every motor off.
  void reset();

  // Mode change requests. Returns Error::NONE, BAD_MODE, BUSY (no reading yet) or
  // FAULT_ACTIVE. Entering POSITION or TWIN from IDLE starts from the measured
  // positions (clamped to the limits), and switching between them keeps the commanded
  // targets, so nothing jumps. IDLE and ESTOP cut the motors at once (through `out`);
  // leaving ESTOP (to IDLE only) needs the ESTOP fault cleared first.
  proto::Error set_mode(proto::Mode m, uint32_t now_us, MotorOutput& out);
  // A target frame from `source` (Port::HOST in POSITION mode, Port::TWIN in TWIN
  // mode). Targets are clamped to the limits. False (ignored) in any other case.
  bool set_targets(proto::Port source, const int16_t (&target_um)[kJoints], uint32_t now_us);
  // Cuts every motor now (writes the command at once) and latches ESTOP.
  void estop(MotorOutput& out);
  // A fault found outside the step (a motor board lost): latched and
  // reported; a joint other than kNoJoint is switched off until the fault is cleared.
  void raise(proto::FaultCode code, uint8_t joint, int32_t detail);
  // Clears latched faults (bit per FaultCode) and re-enables the joints they disabled.
  void clear_faults(uint16_t mask);
  // False while a motor board is not set up (the caller reports MOTOR_BOARD_LOST):
  // every effort 0, in any mode. Once ready again, POSITION and TWIN resume from the
  // measured positions, as entering them from IDLE does, so nothing jumps; no
  // FAULT_CLEAR is needed (the fault stays latched for the host to see).
  void set_motors_ready(bool ready) { motors_ready_ = ready; }
  bool motors_ready() const { return motors_ready_; }

  // One control step on positions in um; bit j of `valid` says joint j was read this
  // cycle. Writes one MotorCommand.
  void step(const int16_t (&position_um)[kJoints], uint16_t valid, uint32_t now_us, MotorOutput& out);

  // Faults raised and not yet taken (a small queue; the oldest are kept when full,
  // the rest still latch in fault_flags()).
  bool pop_fault(FaultEvent& e);

  proto::Mode mode() const { return mode_; }
  // POSITION or TWIN: the motors are under control (else they are being cut).
  bool active() const { return mode_ == proto::Mode::POSITION || mode_ == proto::Mode::TWIN; }
  uint16_t fault_flags() const { return faults_; }
  // Joints switched off by a fault (stall, ADC), bit per joint.
  uint16_t disabled() const { return disabled_; }
  const MotorCommand& command() const { return cmd_; }
  const int16_t* position_um() const { return pos_; }
  const int16_t* request_um() const { return request_; }
  bool watchdog_tripped() const { return wd_tripped_; }

 private:
  void cut(MotorOutput& out);
  // Commanded and requested targets to the measured positions (within the limits).
  void anchor();
  void latch(proto::FaultCode code, uint8_t joint, int32_t detail);
  void disable(uint8_t joint, proto::FaultCode code, int32_t detail);

  struct Joint {
    Pid pid;
    int32_t slew_q8;     // um per step, Q8
    int32_t cmd_q8;      // commanded target, Q8 um (slewed)
    int32_t ff_q16;      // effort per um/step of target motion, Q16
    int32_t ff_sat_um;   // |motion per step| from which FF alone reaches the clip
    int16_t min_um;
    int16_t max_um;
    int16_t stall_effort;
    int16_t stall_pos;   // position when the current saturated run began
    uint16_t stall_steps;  // steps saturated so far
    uint8_t misses;      // steps in a row without a reading
    uint8_t fault;       // FaultCode that disabled it
  };

  Joint j_[kJoints];
  MotorCommand cmd_;
  int16_t pos_[kJoints];
  int16_t request_[kJoints];
  proto::Mode mode_ = proto::Mode::IDLE;
  uint16_t faults_ = 0;
  uint16_t disabled_ = 0;
  uint32_t last_target_us_ = 0;
  uint32_t watchdog_us_ = 200000;
  bool watchdog_stop_ = false;
  bool wd_tripped_ = false;
  bool have_pos_ = false;
  bool motors_ready_ = true;
  bool resume_ = false;  // held off while active: anchor before running again
  uint16_t stall_limit_steps_ = 125;
  int16_t stall_motion_um_ = 200;
  FaultEvent events_[8];
  uint8_t n_events_ = 0;
};

}  // namespace control
}  // namespace tilde
