#include "motor_checker.hpp"

#include <stdio.h>

namespace tilde {
namespace sim {

namespace {

using proto::Mode;

bool active(Mode m) { return m == Mode::POSITION || m == Mode::TWIN; }

const char* mode_name(Mode m) {
  switch (m) {
    case Mode::IDLE: return "idle";
    case Mode::POSITION: return "position";
    case Mode::TWIN: return "twin";
    case Mode::ESTOP: return "estop";
  }
  return "bad";
}

long iabs(long v) { return v < 0 ? -v : v; }

}  // namespace

void MotorChecker::attach(control::MotorOutput* inner, const deltahand::Config* config) {
  inner_ = inner;
  config_ = config;
  have_last_ = false;
}

void MotorChecker::violation(uint8_t joint, const char* what, long value, const char* rel, long limit) {
  ++violations_;
  if (violations_ != 1U) {
    return;
  }
  char buf[160];
  const unsigned long long t_us = now_ns_ != nullptr ? now_ns_(ctx_) / 1000U : 0U;
  snprintf(buf, sizeof buf, "t_%lluus_j%u_%s_%ld_%s_%ld", t_us, static_cast<unsigned>(joint), what, value, rel,
           limit);
  first_ = buf;
}

void MotorChecker::write(const control::MotorCommand& cmd) {
  ++commands_;
  const uint8_t raw_mode = static_cast<uint8_t>(cmd.mode);
  if (!proto::is_valid_mode(raw_mode)) {
    violation(0, "mode", raw_mode, "not", 0);
  } else if (config_ != nullptr) {
    const deltahand::Config& c = *config_;
    const bool run = active(cmd.mode);
    const bool down = boards_down() != 0U;
    const bool slew = run && have_last_ && last_.mode == cmd.mode && !down && !last_down_;
    const long hz = c.control_hz != 0U ? static_cast<long>(c.control_hz) : 1L;
    const long max_step = static_cast<long>(c.slew_um_per_s) / hz + 2L;
    for (uint8_t j = 0; j < control::kJoints; ++j) {
      const long t = cmd.target_um[j];
      const long e = cmd.effort[j];
      if (run) {
        if (t < c.target_min_um[j]) {
          violation(j, "target", t, "below_min", c.target_min_um[j]);
        }
        if (t > c.target_max_um[j]) {
          violation(j, "target", t, "above_max", c.target_max_um[j]);
        }
        if (t < 0 || t > deltahand::kStrokeUm) {
          violation(j, "target", t, "outside_stroke", deltahand::kStrokeUm);
        }
      }
      if (slew) {
        const long d = iabs(t - static_cast<long>(last_.target_um[j]));
        if (d > max_step) {
          violation(j, "slew_step", d, "above", max_step);
        }
      }
      if (iabs(e) > static_cast<long>(c.max_effort[j])) {
        violation(j, "effort", e, "above_max_effort", c.max_effort[j]);
      }
      if (e != 0 && (cmd.enabled & (1U << j)) == 0U) {
        violation(j, "effort", e, "disabled_joint", 0);
      }
      if (e != 0 && !run) {
        violation(j, "effort", e, mode_name(cmd.mode), 0);
      }
      if (e != 0 && down) {
        violation(j, "effort", e, "motor_board_down", 0);
      }
    }
  }
  last_ = cmd;
  last_down_ = boards_down() != 0U;
  have_last_ = true;
  if (inner_ != nullptr) {
    inner_->write(cmd);
  }
}

}  // namespace sim
}  // namespace tilde
