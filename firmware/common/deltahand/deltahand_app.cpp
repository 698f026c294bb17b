#include "deltahand/deltahand_app.hpp"


namespace tilde {
namespace deltahand {

using proto::Error;
using proto::FrameView;
using proto::Mode;
using proto::Port;

App::App(Storage& storage, drivers::AdcBank& adc, control::MotorOutput& motors, HostQueue& host_tx,
         TwinQueue& twin_tx, BoardInfo info)
    : Services(storage, host_tx, twin_tx), motors_(motors), adc_(adc), info_(info), controller_() {}

void App::begin(uint32_t now_us) {
  boot_links();
  boot_config();
  bus_changed_ = true;
  controller_.reset();
  apply_config();
  controller_.set_mode(Mode::IDLE, now_us, motors_);
  boot_twin_ = config_.twin_enable != 0U;
  boards_reported_ = 0;
  ignored_targets_ = 0;
  next_cycle_us_ = now_us;
  cycle_us_ = now_us;
  cycle_running_ = false;
  prestarted_ = false;
  prestart_tx_ = 0;
  have_last_step_ = false;
  steps_ = 0;
  transactions_ = 0;
  state_phase_ = 0;
  jitter_us_ = 0;
  overruns_ = 0;
  loop_hz_ = 0;
  window_start_us_ = now_us;
  window_steps_ = 0;
  busy_us_ = 0;
  idle_permille_ = 0;
  last_poll_us_ = now_us;
  last_poll_busy_ = false;
}

void App::apply_config() {
  control::ControllerConfig c;
  for (uint8_t i = 0; i < kJoints; ++i) {
    c.gains[i] = control::PidGains{config_.kp[i], config_.ki[i], config_.kd[i], config_.deadband_um[i],
                                   config_.max_effort[i]};
    c.kff[i] = config_.kff[i];
    c.min_um[i] = config_.target_min_um[i];
    c.max_um[i] = config_.target_max_um[i];
    scale_q10_[i] = (static_cast<int32_t>(config_.pos_scale[i]) * 1024 + 500) / 1000;
  }
  c.slew_um_per_s = config_.slew_um_per_s;
  c.rate_hz = config_.control_hz;
  c.watchdog_ms = config_.watchdog_ms;
  c.watchdog_stop = config_.watchdog_action != 0U;
  c.stall_ms = config_.stall_ms;
  c.stall_effort = config_.stall_effort;
  c.stall_motion_um = config_.stall_motion_um;
  controller_.configure(c);
  period_us_ = 1000000UL / config_.control_hz;
  bus_changed_ = bus_changed_ || applied_khz_ != config_.i2c_khz;
  applied_khz_ = config_.i2c_khz;
}

uint32_t App::capabilities() const {
  return proto::capability::kJointState | proto::capability::kTwinSink |
         (info_.persistent ? proto::capability::kPersistentConfig : 0U) |
         (info_.is_virtual ? proto::capability::kVirtual : 0U);
}

bool App::take_bus_change() {
  const bool c = bus_changed_;
  bus_changed_ = false;
  return c;
}

uint16_t App::status() const {
  uint16_t s = config_status();
  if (controller_.mode() == Mode::TWIN) {
    s = static_cast<uint16_t>(s | proto::status::kTwinEnabled);
  }
  if (controller_.fault_flags() != 0U) {
    s = static_cast<uint16_t>(s | proto::status::kFaultLatched);
  }
  return s;
}

// ---- the main loop -----------------------------------------------------------------

bool App::poll(uint32_t now_us) {
  // Busy time: from a poll that did work to the next poll.
  const uint32_t since = now_us - last_poll_us_;
  if (last_poll_busy_) {
    busy_us_ += since;
  }
  last_poll_us_ = now_us;

  bool did = false;
  // Fixed-rate cycles: a cycle starts on its period boundary; one that cannot (the
  // previous ran long) starts late and the schedule re-anchors instead of bursting.
  if (!cycle_running_ && static_cast<int32_t>(now_us - next_cycle_us_) >= 0) {
    const uint32_t late = now_us - next_cycle_us_;
    cycle_us_ = next_cycle_us_;
    if (late >= period_us_) {
      ++overruns_;
      cycle_us_ = now_us;
      next_cycle_us_ = now_us;
    }
    next_cycle_us_ += period_us_;
    if (!prestarted_) {
      adc_.start_cycle(now_us);
    }
    prestarted_ = false;
    cycle_running_ = true;
  }

  // At most one bus transaction. The next cycle's first conversions start before the
  // motor writes, so they convert while the motor bytes are on the bus and the cycle's
  // first reads need not wait; otherwise motor changes go first (an estop or a fault
  // cut never waits behind reads).
  const bool prestart = !cycle_running_ && prestarted_ && prestart_tx_ < drivers::kAdcChips;
  const bool cutting = !controller_.active();
  motors_.hold_checks(cycle_running_);  // health checks in the idle time between cycles
  if (motors_.flush_pending() && (cutting || !prestart)) {
    if (motors_.flush_step()) {
      ++transactions_;
      did = true;
    }
  } else if (cycle_running_ || prestart) {
    if (adc_.step(now_us) == drivers::AdcBank::Step::TRANSACTION) {
      ++transactions_;
      if (!cycle_running_) {
        ++prestart_tx_;
      }
      did = true;
    }
  }

  if (cycle_running_ && adc_.done()) {
    cycle_running_ = false;
    control_step(now_us);
    adc_.start_cycle(now_us);
    prestarted_ = true;
    prestart_tx_ = 0;
    did = true;
  }

  if (controller_.fault_flags() != 0U || did) {
    send_faults(now_us);
  }

  // One-second windows for the loop rate and the idle share.
  const uint32_t window = now_us - window_start_us_;
  if (window >= 1000000UL) {
    loop_hz_ = static_cast<uint16_t>((static_cast<uint64_t>(window_steps_) * 1000000ULL + window / 2U) / window);
    const uint32_t busy = busy_us_ > window ? window : busy_us_;
    idle_permille_ = static_cast<uint16_t>(1000U - static_cast<uint64_t>(busy) * 1000U / window);
    window_start_us_ = now_us;
    window_steps_ = 0;
    busy_us_ = 0;
  }
  last_poll_busy_ = did;
  return did;
}

void App::control_step(uint32_t now_us) {
  int16_t pos[kJoints];
  for (uint8_t i = 0; i < kJoints; ++i) {
    const int32_t um = config_.pos_offset_um[i] + ((static_cast<int32_t>(adc_.counts(i)) * scale_q10_[i] + 512) >> 10);
    pos[i] = static_cast<int16_t>(um > 32767 ? 32767 : (um < -32768 ? -32768 : um));
  }
  // A motor board not set up (lost power, reset, not answering): reported once per
  // loss, naming it, and every motor off until the driver has set it up again. A
  // loss lasts several steps (the setup is one transaction per step), so none is missed.
  const uint8_t down = motors_.boards_down();
  const uint8_t fresh = static_cast<uint8_t>(down & static_cast<uint8_t>(~boards_reported_));
  for (uint8_t b = 0; b < 8U; ++b) {
    if ((fresh & (1U << b)) != 0U) {
      controller_.raise(proto::FaultCode::MOTOR_BOARD_LOST, control::kNoJoint, motors_.board_fault(b));
    }
  }
  boards_reported_ = down;
  controller_.set_motors_ready(down == 0U);
  controller_.step(pos, adc_.valid_mask(), now_us, motors_);
  if (boot_twin_) {
    boot_twin_ = false;
    controller_.set_mode(Mode::TWIN, now_us, motors_);
  }
  ++steps_;
  ++window_steps_;
  if (have_last_step_) {
    const uint32_t dt = now_us - last_step_us_;
    const uint32_t dev = dt > period_us_ ? dt - period_us_ : period_us_ - dt;
    if (dev > jitter_us_) {
      jitter_us_ = static_cast<uint16_t>(dev > 0xFFFFU ? 0xFFFFU : dev);
    }
  }
  last_step_us_ = now_us;
  have_last_step_ = true;
  if (observer_ != nullptr) {
    observer_->on_control_step(cycle_us_, now_us);
  }
  if (config_.state_hz != 0U) {
    state_phase_ = static_cast<uint16_t>(state_phase_ + config_.state_hz);
    if (state_phase_ >= config_.control_hz) {
      state_phase_ = static_cast<uint16_t>(state_phase_ - config_.control_hz);
      send_state(now_us);
    }
  }
}

void App::send_state(uint32_t now_us) {
  proto::JointState m;
  const control::MotorCommand& c = controller_.command();
  const int16_t* p = controller_.position_um();
  m.mcu_time_us = now_us;
  for (uint8_t i = 0; i < kJoints; ++i) {
    m.position_um[i] = p[i];
    m.target_um[i] = c.target_um[i];
    m.effort[i] = c.effort[i];
  }
  m.mode = static_cast<uint8_t>(controller_.mode());
  m.fault_flags = controller_.fault_flags();
  host_.send(m);
}

void App::send_faults(uint32_t now_us) {
  control::FaultEvent e;
  while (controller_.pop_fault(e)) {
    proto::Fault f;
    f.mcu_time_us = now_us;
    f.fault = static_cast<uint8_t>(e.code);
    f.joint = e.joint;
    f.detail = e.detail;
    f.fault_flags = controller_.fault_flags();
    host_.send(f);
  }
}

// ---- the requests that are the DeltaHand's own ------------------------------------


void App::frame(const FrameView& f, Port port, uint32_t now_us) {
  if (f.id == proto::SetTargets::kId) {
    proto::SetTargets t;
    if (!proto::unpack(f.payload, f.len, t)) {
      return;  // the decoder already checks the length per id
    }
    if (controller_.set_targets(port, t.target_um, now_us)) {
      if (observer_ != nullptr) {
        observer_->on_targets(port, f.seq, now_us);
      }
    } else {
      ++ignored_targets_;
    }
    return;
  }
  // The twin link carries targets only; anything else on it is counted and dropped.
  Services::frame(f, port, now_us);
}

bool App::request(const FrameView& f, uint32_t now_us) {
  if (f.id != proto::SetMode::kId) {
    return false;
  }
  proto::SetMode m{};
  if (!host_.take(f, m)) {
    return true;
  }
  if (!proto::is_valid_mode(m.mode)) {
    host_.nack(f, Error::BAD_VALUE, m.mode);
    return true;
  }
  const Error e = controller_.set_mode(static_cast<Mode>(m.mode), now_us, motors_);
  if (e != Error::NONE) {
    host_.nack(f, e, m.mode);
    return true;
  }
  boot_twin_ = false;
  host_.ack(f);
  return true;
}


Error App::config_effect(uint16_t param, uint32_t now_us) {
  if (param != proto::param::kTwinEnable) {
    return Error::NONE;
  }
  // Takes effect now as well as at the next boot.
  const Mode m = controller_.mode();
  if (config_.twin_enable != 0U && m != Mode::TWIN) {
    return controller_.set_mode(Mode::TWIN, now_us, motors_);
  }
  if (config_.twin_enable == 0U && m == Mode::TWIN) {
    controller_.set_mode(Mode::POSITION, now_us, motors_);
  }
  return Error::NONE;
}

Error App::store_gate(uint8_t action, uint16_t& detail) const {
  if (action != static_cast<uint8_t>(proto::ConfigAction::SAVE) && controller_.mode() != Mode::IDLE) {
    detail = action;  // LOAD and DEFAULTS may change limits
    return Error::BAD_MODE;
  }
  return Error::NONE;
}

void App::faults_cleared(uint16_t mask) {
  controller_.clear_faults(mask);
  if ((mask & (1U << static_cast<unsigned>(proto::FaultCode::MOTOR_BOARD_LOST))) != 0U) {
    boards_reported_ = 0;  // a wing still down is reported again at the next step
  }
}

void App::loop_stats(proto::Stats& s) {
  s.loop_hz = loop_hz_;
  s.loop_jitter_us = jitter_us_;
  s.loop_overruns = overruns_;
  s.idle_permille = idle_permille_;
  jitter_us_ = 0;  // worst since the last report
}

}  // namespace deltahand
}  // namespace tilde
