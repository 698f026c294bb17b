#include "control/controller.hpp"

namespace tilde {
namespace control {

using proto::Error;
using proto::FaultCode;
using proto::Mode;

namespace {

constexpr uint16_t kAllJoints = static_cast<uint16_t>((1U << kJoints) - 1U);

int32_t clamp32(int64_t v, int32_t lo, int32_t hi) {
  return v < lo ? lo : (v > hi ? hi : static_cast<int32_t>(v));
}

}  // namespace

Controller::Controller() : j_(), cmd_(), pos_(), request_(), events_() { reset(); }

void Controller::configure(const ControllerConfig& c) {
  const int32_t rate = c.rate_hz == 0U ? 1 : static_cast<int32_t>(c.rate_hz);
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    j.pid.configure(c.gains[i], c.rate_hz);
    j.min_um = c.min_um[i] < 0 ? 0 : c.min_um[i];
    j.max_um = c.max_um[i] > kStrokeUm ? kStrokeUm : c.max_um[i];
    j.slew_q8 = clamp32((static_cast<int64_t>(c.slew_um_per_s) * 256 + rate / 2) / rate, 1, INT32_MAX);
    // FF: effort = kff * v[mm/s] = kff * (d_q8 / 256 um per step) * rate / 1000.
    j.ff_q16 = clamp32((static_cast<int64_t>(c.kff[i]) * rate * 65536 + 128000) / 256000, 0, INT32_MAX);
    const int32_t max_effort = c.gains[i].max_effort > 1000U ? 1000 : static_cast<int32_t>(c.gains[i].max_effort);
    const int32_t clip_q16 = 2 * max_effort * 65536;
    j.ff_sat_um = j.ff_q16 > 0 ? clip_q16 / j.ff_q16 + 1 : INT32_MAX;
    const uint16_t se = c.stall_effort < c.gains[i].max_effort ? c.stall_effort : c.gains[i].max_effort;
    j.stall_effort = static_cast<int16_t>(se == 0U ? 1U : se);
    j.stall_steps = 0;
    // Keep the commanded target within the (possibly new) limits.
    const int32_t lo = static_cast<int32_t>(j.min_um) * 256;
    const int32_t hi = static_cast<int32_t>(j.max_um) * 256;
    j.cmd_q8 = j.cmd_q8 < lo ? lo : (j.cmd_q8 > hi ? hi : j.cmd_q8);
    request_[i] = request_[i] < j.min_um ? j.min_um : (request_[i] > j.max_um ? j.max_um : request_[i]);
  }
  watchdog_us_ = static_cast<uint32_t>(c.watchdog_ms) * 1000U;
  watchdog_stop_ = c.watchdog_stop;
  const uint32_t steps = (static_cast<uint32_t>(c.stall_ms) * static_cast<uint32_t>(rate) + 999U) / 1000U;
  stall_limit_steps_ = static_cast<uint16_t>(steps < 1U ? 1U : (steps > 60000U ? 60000U : steps));
  stall_motion_um_ = static_cast<int16_t>(c.stall_motion_um > 20000U ? 20000U : c.stall_motion_um);
}

void Controller::reset() {
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    j.pid.reset(0);
    j.cmd_q8 = static_cast<int32_t>(j.min_um) * 256;
    j.stall_steps = 0;
    j.misses = 0;
    j.fault = 0;
    pos_[i] = 0;
    request_[i] = j.min_um;
    cmd_.effort[i] = 0;
    cmd_.target_um[i] = j.min_um;
  }
  cmd_.enabled = kAllJoints;
  cmd_.mode = Mode::IDLE;
  mode_ = Mode::IDLE;
  faults_ = 0;
  disabled_ = 0;
  wd_tripped_ = false;
  have_pos_ = false;
  motors_ready_ = true;
  resume_ = false;
  n_events_ = 0;
}

void Controller::cut(MotorOutput& out) {
  for (uint8_t i = 0; i < kJoints; ++i) {
    cmd_.effort[i] = 0;
  }
  cmd_.mode = mode_;
  out.write(cmd_);
}

Error Controller::set_mode(Mode m, uint32_t now_us, MotorOutput& out) {
  const uint16_t estop_bit = static_cast<uint16_t>(1U << static_cast<unsigned>(FaultCode::ESTOP));
  switch (m) {
    case Mode::ESTOP:
      estop(out);
      return Error::NONE;
    case Mode::IDLE:
      if (mode_ == Mode::ESTOP && (faults_ & estop_bit) != 0U) {
        return Error::FAULT_ACTIVE;
      }
      mode_ = Mode::IDLE;
      cut(out);
      return Error::NONE;
    case Mode::POSITION:
    case Mode::TWIN:
      if (mode_ == Mode::ESTOP) {
        return Error::BAD_MODE;
      }
      if (!have_pos_) {
        return Error::BUSY;
      }
      if (mode_ == Mode::IDLE) {
        anchor();  // start where the joints are, within the limits
        resume_ = false;
      } else {
        // Handover between sources: carry on from the commanded targets.
        for (uint8_t i = 0; i < kJoints; ++i) {
          request_[i] = static_cast<int16_t>((j_[i].cmd_q8 + 128) >> 8);
        }
      }
      mode_ = m;
      last_target_us_ = now_us;
      wd_tripped_ = false;
      return Error::NONE;
  }
  return Error::BAD_VALUE;
}

void Controller::anchor() {
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    const int16_t p = pos_[i];
    const int16_t t = p < j.min_um ? j.min_um : (p > j.max_um ? j.max_um : p);
    j.cmd_q8 = static_cast<int32_t>(t) * 256;
    request_[i] = t;
    j.pid.reset(p);
    j.stall_steps = 0;
  }
}

bool Controller::set_targets(proto::Port source, const int16_t (&target_um)[kJoints], uint32_t now_us) {
  const bool ok = (mode_ == Mode::POSITION && source == proto::Port::HOST) ||
                  (mode_ == Mode::TWIN && source == proto::Port::TWIN);
  if (!ok) {
    return false;
  }
  for (uint8_t i = 0; i < kJoints; ++i) {
    const int16_t t = target_um[i];
    const Joint& j = j_[i];
    request_[i] = t < j.min_um ? j.min_um : (t > j.max_um ? j.max_um : t);
  }
  last_target_us_ = now_us;
  wd_tripped_ = false;
  return true;
}

void Controller::estop(MotorOutput& out) {
  mode_ = Mode::ESTOP;
  latch(FaultCode::ESTOP, kNoJoint, 0);
  cut(out);
}

void Controller::latch(FaultCode code, uint8_t joint, int32_t detail) {
  faults_ = static_cast<uint16_t>(faults_ | (1U << static_cast<unsigned>(code)));
  if (n_events_ < sizeof events_ / sizeof events_[0]) {
    events_[n_events_++] = FaultEvent{code, joint, detail};
  }
}

void Controller::disable(uint8_t joint, FaultCode code, int32_t detail) {
  disabled_ = static_cast<uint16_t>(disabled_ | (1U << joint));
  j_[joint].fault = static_cast<uint8_t>(code);
  latch(code, joint, detail);
}

void Controller::raise(FaultCode code, uint8_t joint, int32_t detail) {
  if (joint < kJoints) {
    if ((disabled_ & (1U << joint)) == 0U) {
      disable(joint, code, detail);
    }
  } else {
    latch(code, joint, detail);
  }
}

void Controller::clear_faults(uint16_t mask) {
  faults_ = static_cast<uint16_t>(faults_ & ~mask);
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    if ((disabled_ & (1U << i)) != 0U && (mask & (1U << j.fault)) != 0U) {
      disabled_ = static_cast<uint16_t>(disabled_ & ~(1U << i));
      j.fault = 0;
      j.misses = 0;
      j.stall_steps = 0;
      j.pid.reset(pos_[i]);
    }
  }
  const uint16_t wd_bits = static_cast<uint16_t>((1U << static_cast<unsigned>(FaultCode::WATCHDOG)) |
                                                 (1U << static_cast<unsigned>(FaultCode::TWIN_LINK_LOST)));
  if ((mask & wd_bits) != 0U) {
    wd_tripped_ = false;  // still silent: it trips (and reports) again
  }
}

bool Controller::pop_fault(FaultEvent& e) {
  if (n_events_ == 0U) {
    return false;
  }
  e = events_[0];
  for (uint8_t i = 1; i < n_events_; ++i) {
    events_[i - 1U] = events_[i];
  }
  --n_events_;
  return true;
}

void Controller::step(const int16_t (&position_um)[kJoints], uint16_t valid, uint32_t now_us, MotorOutput& out) {
  // Readings: a missing or out-of-range one switches its joint off.
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    const uint16_t bit = static_cast<uint16_t>(1U << i);
    if ((valid & bit) == 0U) {
      if (j.misses < 255U) {
        ++j.misses;
      }
      if (j.misses >= kAdcMissSteps && (disabled_ & bit) == 0U) {
        disable(i, FaultCode::ADC_TIMEOUT, j.misses);
      }
      continue;
    }
    j.misses = 0;
    const int16_t p = position_um[i];
    if (p < -kRangeMarginUm || p > kStrokeUm + kRangeMarginUm) {
      valid = static_cast<uint16_t>(valid & ~bit);
      if ((disabled_ & bit) == 0U) {
        disable(i, FaultCode::ADC_RANGE, p);
      }
      continue;
    }
    pos_[i] = p;
  }
  have_pos_ = true;

  bool run = active();
  if (run && static_cast<uint32_t>(now_us - last_target_us_) > watchdog_us_) {
    if (!wd_tripped_) {
      wd_tripped_ = true;
      latch(mode_ == Mode::TWIN ? FaultCode::TWIN_LINK_LOST : FaultCode::WATCHDOG, kNoJoint,
            static_cast<int32_t>((now_us - last_target_us_) / 1000U));
      // Hold: the target stops where the slewed target is now.
      for (uint8_t i = 0; i < kJoints; ++i) {
        request_[i] = static_cast<int16_t>((j_[i].cmd_q8 + 128) >> 8);
      }
    }
  }
  if (wd_tripped_ && watchdog_stop_) {
    run = false;
  }
  // A motor board not set up: everything off; back up, start again from here.
  if (!motors_ready_) {
    resume_ = resume_ || active();
    run = false;
  } else if (run && resume_) {
    anchor();
    resume_ = false;
  }

  const uint16_t live = static_cast<uint16_t>(valid & ~disabled_);
  for (uint8_t i = 0; i < kJoints; ++i) {
    Joint& j = j_[i];
    const int16_t p = pos_[i];
    int32_t u = 0;
    if (run && (live & (1U << i)) != 0U) {
      // Slew the commanded target toward the (already limited) request.
      int32_t d = static_cast<int32_t>(request_[i]) * 256 - j.cmd_q8;
      if (d > j.slew_q8) {
        d = j.slew_q8;
      } else if (d < -j.slew_q8) {
        d = -j.slew_q8;
      }
      j.cmd_q8 += d;
      const int16_t t = static_cast<int16_t>((j.cmd_q8 + 128) >> 8);
      cmd_.target_um[i] = t;
      u = j.pid.step(t, p);
      // Feed-forward of the commanded target's velocity.
      if (j.ff_q16 != 0) {
        const int32_t ad = d < 0 ? -d : d;
        const int32_t ff = ad >= j.ff_sat_um ? 2000 : (ad * j.ff_q16 + 32768) >> 16;
        u += d < 0 ? -ff : ff;
      }
      const int32_t max = j.pid.max_effort();
      u = u > max ? max : (u < -max ? -max : u);
      // Past a limit, never push further out.
      if ((p >= j.max_um && u > 0) || (p <= j.min_um && u < 0)) {
        u = 0;
      }
      // Stall: saturated for stall_ms without moving stall_motion_um.
      const int32_t au = u < 0 ? -u : u;
      if (u != 0 && au >= j.stall_effort) {
        if (j.stall_steps == 0U) {
          j.stall_pos = p;
        }
        if (++j.stall_steps >= stall_limit_steps_) {
          const int32_t moved = static_cast<int32_t>(p) - j.stall_pos;
          if ((moved < 0 ? -moved : moved) < stall_motion_um_) {
            disable(i, FaultCode::STALL, p);
            u = 0;
          }
          j.stall_steps = 0;
        }
      } else {
        j.stall_steps = 0;
      }
    } else {
      j.pid.reset(p);
      j.stall_steps = 0;
      cmd_.target_um[i] = static_cast<int16_t>((j.cmd_q8 + 128) >> 8);
    }
    cmd_.effort[i] = static_cast<int16_t>(u);
  }
  cmd_.enabled = static_cast<uint16_t>(kAllJoints & ~disabled_);
  cmd_.mode = mode_;
  out.write(cmd_);
}

}  // namespace control
}  // namespace tilde
