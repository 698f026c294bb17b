// The control protocol of deltahand_sim (firmware/sim/README.md has the table).
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include <sstream>
#include <string>
#include <vector>

#include "deltahand_feather/board_map.hpp"
#include "harness.hpp"

namespace tilde {
namespace sim {

namespace {

constexpr uint64_t kMaxRunUs = 1000000000000ULL;  // 11.6 days per run

bool parse_u64(const std::string& s, uint64_t max, uint64_t& out) { return sim_parse_u64(s.c_str(), max, &out) == 0; }

bool parse_double(const std::string& s, double lo, double hi, double& out) {
  if (s.empty()) {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const double v = strtod(s.c_str(), &end);
  if (errno != 0 || end == s.c_str() || *end != '\0' || !std::isfinite(v) || v < lo || v > hi) {
    return false;
  }
  out = v;
  return true;
}

bool parse_joint(const std::string& s, uint8_t& j) {
  uint64_t v = 0;
  if (!parse_u64(s, Board::kJoints - 1U, v)) {
    return false;
  }
  j = static_cast<uint8_t>(v);
  return true;
}

// A chip: index 0..2, or its I2C address (0x48.. / 0x60..) from `addr`.
bool parse_chip(const std::string& s, const uint8_t (&addr)[3], uint8_t& chip) {
  uint64_t v = 0;
  if (!parse_u64(s, 0x7F, v)) {
    return false;
  }
  for (uint8_t i = 0; i < 3; ++i) {
    if (v == i || v == addr[i]) {
      chip = i;
      return true;
    }
  }
  return false;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream in(line);
  std::string w;
  while (in >> w) {
    out.push_back(w);
  }
  return out;
}

const char* app_mode_name(proto::Mode m) {
  switch (m) {
    case proto::Mode::IDLE: return "idle";
    case proto::Mode::POSITION: return "position";
    case proto::Mode::TWIN: return "twin";
    case proto::Mode::ESTOP: return "estop";
  }
  return "?";
}

constexpr const char* kHelp =
    "ok run <us> | time | pos | wiper | drive | block <j> <um> | unblock <j> | load <j> <per_s> [<rest_um>] | "
    "place <j> <um> | pot open <j> [<mv>] | pot ok <j> | adc absent|present <chip> | "
    "motor absent|present|off|on <board> | reset | upload | stats | help | quit";

}  // namespace

std::string Harness::stats_line() const {
  const Board& b = *board_;
  const Board::Counters& n = b.counters();
  const MotorChecker& ck = b.checker();
  const deltahand::App& app = b.app();
  const double wall = wall_now() - wall_start_;
  const double sim_s = static_cast<double>(time_ns()) * 1e-9;
  char buf[2048];
  snprintf(buf, sizeof buf,
           "stats sim_us=%" PRIu64 " board_us=%" PRIu64 " control_steps=%" PRIu32 " control_steps_total=%" PRIu64
           " i2c_busy_us=%" PRIu64 " i2c_transactions=%" PRIu64 " i2c_errors=%" PRIu64 " i2c_bytes=%" PRIu64 " adc_conversions=%" PRIu64
           " host_rx=%" PRIu64 " host_tx=%" PRIu64 " twin_rx=%" PRIu64 " twin_tx=%" PRIu64 " twin_rx_lost=%" PRIu64
           " host_rx_queued=%zu twin_rx_queued=%zu host_nopeer=%" PRIu64 " twin_nopeer=%" PRIu64
           " host_drops=%" PRIu64 " twin_drops=%" PRIu64 " targets=%" PRIu64 " checker_commands=%" PRIu64
           " checker_violations=%" PRIu64 " checker_first=%s passes=%" PRIu64 " idle_passes=%" PRIu64
           " resets=%" PRIu64 " storage_writes=%" PRIu64 " storage_errors=%" PRIu64
           " wall_s=%.3f speed=%.3f max_speed=%.3f rt_lag_events=%" PRIu64
           " rt_lag_s=%.3f mode=%s app_mode=%s fault_flags=%u disabled=%u status=%u motors_down=%u",
           time_ns() / 1000U, b.now_ns() / 1000U, app.control_steps(), n.control_steps, b.bus().busy_ns() / 1000U,
           b.bus().transactions(), n.i2c_errors, b.bus().bytes(), b.adc_conversions(), n.host_rx, n.host_tx, n.twin_rx, n.twin_tx,
           n.twin_rx_lost, host_->input_pending() + b.host_input_pending(),
           twin_->input_pending() + b.twin_wire_queued(), host_->drops_nopeer(), twin_->drops_nopeer(),
           host_->drops_overflow(), twin_->drops_overflow(), n.targets, ck.commands(), ck.violations(),
           ck.first().c_str(), n.passes, n.idle_passes, resets_, b.storage().writes(), b.storage().save_errors(),
           wall, wall > 0.0 ? sim_s / wall : 0.0,
           busy_s_ > 0.0 ? static_cast<double>(busy_ns_) * 1e-9 / busy_s_ : 0.0, pace_.lag_events, pace_.lag_s,
           mode_name(o_.mode), app_mode_name(app.controller().mode()),
           static_cast<unsigned>(app.controller().fault_flags()), static_cast<unsigned>(app.controller().disabled()),
           static_cast<unsigned>(app.status()), static_cast<unsigned>(b.motors().boards_down()));
  return buf;
}

bool Harness::handle(ControlChannel::Client& c, const std::string& line) {
  const std::vector<std::string> a = split(line);
  if (a.empty()) {
    return false;
  }
  trace_.flush();  // a client that asks something sees the trace so far
  Board& b = *board_;
  const std::string& cmd = a[0];
  auto reply = [this, &c](const std::string& s) { control_->reply(&c, s); };
  auto ok_time = [this]() { return "ok " + std::to_string(time_ns() / 1000U); };

  if (cmd == "run") {
    uint64_t us = 0;
    if (a.size() != 2 || !parse_u64(a[1], kMaxRunUs, us)) {
      reply("err usage: run <us>");
      return false;
    }
    if (o_.mode == TimeMode::LOCKSTEP) {
      lock_ns_ += us * 1000U;
      run_target_ns_ = lock_ns_;
    } else {
      run_target_ns_ = b.now_ns() + us * 1000U;
    }
    if (b.now_ns() >= run_target_ns_) {
      reply(ok_time());
      return false;
    }
    run_pending_ = true;
    return true;
  }
  if (cmd == "time" && a.size() == 1) {
    reply("time " + std::to_string(time_ns() / 1000U) + " " + std::to_string(b.now_ns()));
  } else if (cmd == "pos" && a.size() == 1) {
    std::string s = "pos";
    for (uint8_t j = 0; j < Board::kJoints; ++j) {
      s += " " + std::to_string(lround(b.plant(j).position_mm() * 1000.0));
    }
    reply(s);
  } else if (cmd == "wiper" && a.size() == 1) {
    std::string s = "wiper";
    for (uint8_t j = 0; j < Board::kJoints; ++j) {
      s += " " + std::to_string(lround(b.plant(j).wiper_volts_clean() * 1000.0));
    }
    reply(s);
  } else if (cmd == "drive" && a.size() == 1) {
    std::string s = "drive";
    for (uint8_t j = 0; j < Board::kJoints; ++j) {
      s += " " + std::to_string(lround(b.drive(j) * 1000.0));
    }
    reply(s);
  } else if (cmd == "block") {
    uint8_t j = 0;
    double um = 0.0;
    if (a.size() != 3 || !parse_joint(a[1], j) || !parse_double(a[2], 0.0, 20000.0, um)) {
      reply("err usage: block <joint 0..11> <um 0..20000>");
    } else {
      b.plant(j).set_block(um * 1e-3);
      trace_.line(b.now_ns(), "ctl block %u %.0f", static_cast<unsigned>(j), um);
      reply("ok");
    }
  } else if (cmd == "unblock") {
    uint8_t j = 0;
    if (a.size() != 2 || !parse_joint(a[1], j)) {
      reply("err usage: unblock <joint 0..11>");
    } else {
      b.plant(j).clear_block();
      trace_.line(b.now_ns(), "ctl unblock %u", static_cast<unsigned>(j));
      reply("ok");
    }
  } else if (cmd == "load") {
    uint8_t j = 0;
    double v = 0.0;
    double rest = 0.0;
    if ((a.size() != 3 && a.size() != 4) || !parse_joint(a[1], j) || !parse_double(a[2], 0.0, 1e6, v) ||
        (a.size() == 4 && !parse_double(a[3], 0.0, 20000.0, rest))) {
      reply("err usage: load <joint 0..11> <(mm/s)/mm >= 0> [<rest_um 0..20000>]");
    } else {
      if (a.size() == 3) {
        rest = b.plant(j).params().load_rest_mm * 1e3;
      }
      b.plant(j).set_load(v, rest * 1e-3);
      trace_.line(b.now_ns(), "ctl load %u %g %.0f", static_cast<unsigned>(j), v, rest);
      reply("ok");
    }
  } else if (cmd == "place") {
    uint8_t j = 0;
    double um = 0.0;
    if (a.size() != 3 || !parse_joint(a[1], j) || !parse_double(a[2], 0.0, 20000.0, um)) {
      reply("err usage: place <joint 0..11> <um 0..20000>");
    } else {
      b.plant(j).place(um * 1e-3);
      trace_.line(b.now_ns(), "ctl place %u %.0f", static_cast<unsigned>(j), um);
      reply("ok");
    }
  } else if (cmd == "pot") {
    uint8_t j = 0;
    double mv = b.plant(0).params().open_v * 1e3;
    const bool open = a.size() >= 2 && a[1] == "open";
    const bool fine = a.size() >= 2 && a[1] == "ok";
    if ((!open && !fine) || a.size() < 3 || !parse_joint(a[2], j) || (fine && a.size() != 3) ||
        (open && a.size() > 4) || (open && a.size() == 4 && !parse_double(a[3], -6000.0, 6000.0, mv))) {
      reply("err usage: pot open <joint 0..11> [<mv>] | pot ok <joint 0..11>");
    } else if (open) {
      b.plant(j).set_open_volts(mv * 1e-3);
      b.plant(j).set_pot_open(true);
      trace_.line(b.now_ns(), "ctl pot open %u %.0f", static_cast<unsigned>(j), mv);
      reply("ok");
    } else {
      b.plant(j).set_pot_open(false);
      trace_.line(b.now_ns(), "ctl pot ok %u", static_cast<unsigned>(j));
      reply("ok");
    }
  } else if (cmd == "adc" || cmd == "motor") {
    const bool adc = cmd == "adc";
    uint8_t chip = 0;
    const std::string what = a.size() == 3 ? a[1] : "";
    const bool absent = what == "absent";
    const bool present = what == "present";
    const bool power = !adc && (what == "off" || what == "on");  // the wing's supply
    if ((!absent && !present && !power) || !parse_chip(a[2], adc ? board::kAdcAddr : board::kMotorAddr, chip)) {
      reply(adc ? "err usage: adc absent|present <chip 0..2 or 0x48..0x4a>"
                : "err usage: motor absent|present|off|on <board 0..2 or 0x60..0x62>");
    } else {
      if (power) {
        b.set_motor_power(chip, what == "on");
      } else if (adc) {
        b.set_adc_present(chip, present);
      } else {
        b.set_motor_present(chip, present);
      }
      trace_.line(b.now_ns(), "ctl %s %s %u", cmd.c_str(), what.c_str(), static_cast<unsigned>(chip));
      reply("ok");
    }
  } else if (cmd == "reset" && a.size() == 1) {
    trace_.line(b.now_ns(), "reset control");
    b.power_on();
    ++resets_;
    reply(ok_time());
  } else if (cmd == "upload" && a.size() == 1) {
    // A firmware upload as PlatformIO runs bossac (--erase): the stored rows erased, then a reset.
    trace_.line(b.now_ns(), "upload: storage erased, reset");
    const bool erased = b.storage().erase();
    b.power_on();
    ++resets_;
    reply(erased ? ok_time() : "err storage file not written");
  } else if (cmd == "stats" && a.size() == 1) {
    reply(stats_line());
  } else if (cmd == "help") {
    reply(kHelp);
  } else if (cmd == "quit" && a.size() == 1) {
    reply("ok");
    quit_ = true;
    return true;  // nothing after it is handled
  } else if (cmd == "time" || cmd == "pos" || cmd == "wiper" || cmd == "drive" || cmd == "reset" || cmd == "upload" || cmd == "stats" || cmd == "quit") {
    reply("err usage: " + cmd + " (no arguments)");
  } else {
    reply("err unknown command '" + cmd + "' (try help)");
  }
  return false;
}

}  // namespace sim
}  // namespace tilde
