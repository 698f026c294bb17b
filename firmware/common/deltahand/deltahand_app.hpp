// The DeltaHand's behaviour, independent of the board: the I2C schedule (ADCs in
// parallel, changed motor registers), the fixed-rate control step (PID + safety, in
// control::Controller, the only writer of motor outputs), the host and twin
// protocol, the JOINT_STATE stream and FAULT messages, and the STATS counters.
//
// A board's main loop only moves bytes in and out and calls poll() with its clock:
//   app.on_host_bytes(...); app.on_twin_bytes(...); app.poll(micros()); drain queues
// poll() makes at most one I2C transaction, so serial bytes are served between them.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "control/controller.hpp"
#include "control/motor_output.hpp"
#include "deltahand/deltahand_config.hpp"
#include "drivers/adc_bank.hpp"
#include "link/tx_queue.hpp"
#include "protocol/frame.hpp"
#include "services/board_services.hpp"
#include "storage/storage.hpp"

namespace tilde {
namespace deltahand {

constexpr uint16_t kHostQueue = 1024;
constexpr uint16_t kTwinQueue = 256;
using HostQueue = TxQueue<kHostQueue>;
using TwinQueue = TxQueue<kTwinQueue>;

// Hooks for simulators and tests (traces, checks). All default to nothing.
class Observer {
 public:
  // A SET_TARGETS frame was accepted as the new request, from `port`.
  virtual void on_targets(proto::Port port, uint16_t seq, uint32_t now_us) {
    (void)port; (void)seq; (void)now_us;
  }
  // A control step ran on positions sampled in the cycle that began at cycle_us.
  virtual void on_control_step(uint32_t cycle_us, uint32_t now_us) {
    (void)cycle_us; (void)now_us;
  }

 protected:
  ~Observer() = default;
};

class App;
using Services = services::BoardServices<App, Config, HostQueue, TwinQueue>;

// HELLO, PING, CONFIG_*, STATS_GET and FAULT_CLEAR are the board services'
// (services/board_services.hpp); the app keeps the mode, the targets, the faults and
// the control loop.
class App : public Services {
 public:
  // The board builds the drivers on its bus with its wiring (board_map.hpp) and hands
  // them over: `adc` reads the 12 positions, `motors` is the real motor driver
  // (drivers::MotorBank) or a checker wrapping it.
  App(Storage& storage, drivers::AdcBank& adc, control::MotorOutput& motors, HostQueue& host_tx, TwinQueue& twin_tx,
      BoardInfo info);

  // Boots: loads the stored configuration (defaults, flagged, if missing or corrupt),
  // resets all runtime state, motors coasting, mode IDLE. Calling it again is a reset.
  void begin(uint32_t now_us);

  // One pass of the main loop. Returns true if it did something (a transaction,
  // a control step, a frame); false means the board may idle briefly.
  bool poll(uint32_t now_us);

  void set_observer(Observer* o) { observer_ = o; }

  const control::Controller& controller() const { return controller_; }
  uint16_t status() const;
  // INFO's capability bits.
  uint32_t capabilities() const;
  // True once after I2C_KHZ changed (and after begin()): the board sets its bus clock.
  bool take_bus_change();
  uint32_t control_steps() const { return steps_; }
  // SET_TARGETS frames that arrived while their source was not in control (counted, ignored).
  uint32_t ignored_targets() const { return ignored_targets_; }
  // Bus transactions made since begin() (for the bus budget).
  uint32_t transactions() const { return transactions_; }

 private:
  friend Services;
  // The board services' interface (see there).
  static constexpr bool kLoadClearsDefaults = false;  // LOAD keeps CALIBRATION_DEFAULTS
  proto::BoardKind kind() const { return info_.kind; }
  const services::Uid& uid() const { return info_.uid; }
  void apply_config();
  void loop_stats(proto::Stats& s);
  void frame(const proto::FrameView& f, proto::Port port, uint32_t now_us);
  bool request(const proto::FrameView& f, uint32_t now_us);
  proto::Mode mode() const { return controller_.mode(); }
  proto::Error config_effect(uint16_t param, uint32_t now_us);
  proto::Error store_gate(uint8_t action, uint16_t& detail) const;
  void faults_cleared(uint16_t mask);

  void control_step(uint32_t now_us);
  void send_state(uint32_t now_us);
  void send_faults(uint32_t now_us);

  control::MotorOutput& motors_;
  drivers::AdcBank& adc_;
  BoardInfo info_;
  control::Controller controller_;
  Observer* observer_ = nullptr;
  bool bus_changed_ = true;
  uint16_t applied_khz_ = 0;  // I2C_KHZ the bus was last told
  bool boot_twin_ = false;  // TWIN_ENABLE stored: enter TWIN once positions are in
  uint8_t boards_reported_ = 0;  // motor boards down at the last step (MOTOR_BOARD_LOST sent)
  uint32_t ignored_targets_ = 0;
  int32_t scale_q10_[kJoints] = {};  // um per count, Q10
  // Fixed-rate loop.
  uint32_t period_us_ = 4000;
  uint32_t next_cycle_us_ = 0;
  uint32_t cycle_us_ = 0;
  bool cycle_running_ = false;
  // The next cycle's first conversions start right after a cycle's reads, so they
  // overlap the control step and the motor writes; only those starts (one per chip)
  // may go on the bus before the cycle's own start time.
  bool prestarted_ = false;
  uint8_t prestart_tx_ = 0;
  uint32_t last_poll_us_ = 0;
  bool last_poll_busy_ = false;
  uint32_t last_step_us_ = 0;
  bool have_last_step_ = false;
  uint32_t steps_ = 0;
  uint32_t transactions_ = 0;
  uint16_t state_phase_ = 0;
  // Loop timing for STATS: worst period deviation since the last report, overruns,
  // steps and busy time in the current one-second window.
  uint16_t jitter_us_ = 0;
  uint32_t overruns_ = 0;
  uint16_t loop_hz_ = 0;
  uint32_t window_start_us_ = 0;
  uint32_t window_steps_ = 0;
  uint32_t busy_us_ = 0;
  uint16_t idle_permille_ = 0;
};

}  // namespace deltahand
}  // namespace tilde
