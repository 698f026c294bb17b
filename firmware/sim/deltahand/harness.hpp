// deltahand_sim's event loop: the board, its two serial ports, the control channel,
// the trace, and simulated time paced per mode (firmware/sim/README.md):
//   realtime  simulated time follows the wall clock, in slices of at most 250 us,
//             sleeping when ahead; more than 20 ms behind, the time is given up
//             (rt_lag_events / rt_lag_s) rather than caught up in a burst
//             (common/sim_pace.h, as in telehand_sim);
//   fast      flat out, in 250 us slices;
//   lockstep  time moves only on `run <us>`; runs add up exactly (see time_ns()).
#pragma once

#include <stdint.h>

#include <memory>
#include <string>
#include <vector>

#include "board.hpp"
#include "common/sim_pace.h"
#include "control.hpp"
#include "ports.hpp"
#include "trace.hpp"

namespace tilde {
namespace sim {

enum class TimeMode { REALTIME, FAST, LOCKSTEP };

const char* mode_name(TimeMode m);

struct HarnessOptions {
  BoardOptions board;
  PortSpec host = port_spec(SIM_PORT_PTY);
  PortSpec twin = port_spec(SIM_PORT_PTY);
  PortSpec control = port_spec(SIM_PORT_TCP);
  TimeMode mode = TimeMode::REALTIME;
  std::string trace_path;
  uint64_t limit_ns = 0;  // --seconds; 0 = none
  bool verbose = false;
  bool fail_on_violation = false;
  bool trace_wall = false;  // a `wall` line per run slice: host CLOCK_MONOTONIC around it
};

// Exit statuses.
constexpr int kExitOk = 0;
constexpr int kExitSetup = SIM_EXIT_SETUP;
constexpr int kExitViolation = 2;

class Harness {
 public:
  // `out_fd`: the real stdout (banner, stdin-mode replies).
  Harness(const HarnessOptions& options, int out_fd);
  ~Harness();

  // Opens everything, prints the banner, runs until the end; returns the exit status.
  // Throws std::runtime_error on a setup failure.
  int run();

 private:
  int loop();
  void io_poll(double timeout_s);
  void move_input();
  void move_output();
  void finish_run_if_due();
  // The harness clock: in lockstep the exact sum of the runs (the board's own clock
  // may be ahead of it by what its last pass overran); otherwise the board's clock.
  uint64_t time_ns() const;

  // commands.cpp
  bool handle(ControlChannel::Client& c, const std::string& line);
  std::string stats_line() const;

  HarnessOptions o_;
  int out_fd_;
  Trace trace_;
  std::unique_ptr<Board> board_;
  std::unique_ptr<SerialPort> host_;
  std::unique_ptr<SerialPort> twin_;
  std::unique_ptr<ControlChannel> control_;
  std::vector<uint8_t> scratch_;

  bool quit_ = false;
  bool run_pending_ = false;
  uint64_t run_target_ns_ = 0;
  uint64_t lock_ns_ = 0;

  double wall_start_ = 0.0;
  sim_pace_t pace_{};  // realtime
  double busy_s_ = 0.0;
  uint64_t busy_ns_ = 0;
  double trace_next_flush_ = 0.0;
  uint64_t resets_ = 0;
};

}  // namespace sim
}  // namespace tilde
