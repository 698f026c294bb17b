// deltahand_sim: the virtual DeltaHand. The real DeltaHand firmware core
// (deltahand::App, the controller, the real I2C drivers) on a simulated Feather M0:
// register-level ADS1015 / PCA9685 models on a timed I2C bus, twelve actuator plants,
// the USB host link and the Serial1 twin UART as ptys or TCP sockets, driven over a
// control channel. firmware/sim/README.md is the reference; `--help` the summary.
//
// Exit status: 0 normal end (quit, SIGINT/SIGTERM, --seconds reached, stdin closed
// in --control stdin mode); 1 bad arguments or setup failure (a port, the storage or
// trace file); 2 --fail-on-violation and the motor checker saw a violation.
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmath>
#include <exception>
#include <string>

#include "harness.hpp"

namespace {

using tilde::sim::HarnessOptions;
using tilde::sim::kExitSetup;
using tilde::sim::PortSpec;
using tilde::sim::TimeMode;

const char kUsage[] =
    "usage: deltahand_sim [--host pty|tcp:PORT] [--twin pty|tcp:PORT|dev:PATH]\n"
    "       [--control tcp:PORT|stdin] [--mode realtime|fast|lockstep] [--storage FILE]\n"
    "       [--trace FILE] [--trace-host] [--trace-wall] [--seconds S] [--seed N] [--verbose] [--fail-on-violation]\n"
    "       plant:  [--start-um UM] [--load PER_S] [--load-rest-um UM] [--vmax MM_S] [--dead-zone F]\n"
    "               [--tau-ms MS] [--backlash-um UM] [--noise-mv MV] [--open-mv MV]\n"
    "       board:  [--step-cpu-us US] [--loop-cpu-us US] [--byte-cpu-us US] [--idle-us US] [--i2c-gap-us US]\n"
    "TCP ports bind 127.0.0.1; port 0 picks a free one. See firmware/sim/README.md.\n";

[[noreturn]] void die(const std::string& msg) { sim_die("%s", msg.c_str()); }

double number(const char* opt, const char* s, double lo, double hi) {
  char* end = nullptr;
  errno = 0;
  const double v = strtod(s, &end);
  if (errno != 0 || end == s || *end != '\0' || !std::isfinite(v) || v < lo || v > hi) {
    die(std::string("bad ") + opt + " value '" + s + "' (" + std::to_string(lo) + " .. " + std::to_string(hi) + ")");
  }
  return v;
}

uint64_t ns_of_us(double us) { return static_cast<uint64_t>(std::llround(us * 1000.0)); }

HarnessOptions parse_args(int argc, char** argv) {
  HarnessOptions o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      fputs(kUsage, stdout);
      exit(0);
    }
    if (a == "--verbose" || a == "-v") {
      o.verbose = true;
      continue;
    }
    if (a == "--trace-host") {
      o.board.trace_host = true;
      continue;
    }
    if (a == "--trace-wall") {
      o.trace_wall = true;
      continue;
    }
    if (a == "--fail-on-violation") {
      o.fail_on_violation = true;
      continue;
    }
    if (i + 1 >= argc) {
      fputs(kUsage, stderr);
      die("option '" + a + "' is unknown or needs a value");
    }
    const char* v = argv[++i];
    tilde::sim::ActuatorParams& p = o.board.plant;
    if (a == "--host") {
      if (!tilde::sim::parse_port_spec(v, true, false, false, o.host)) {
        die(std::string("bad --host value '") + v + "' (expected pty or tcp:PORT)");
      }
    } else if (a == "--twin") {
      if (!tilde::sim::parse_port_spec(v, true, true, false, o.twin)) {
        die(std::string("bad --twin value '") + v + "' (expected pty, tcp:PORT or dev:PATH)");
      }
    } else if (a == "--control") {
      if (!tilde::sim::parse_port_spec(v, false, false, true, o.control)) {
        die(std::string("bad --control value '") + v + "' (expected tcp:PORT or stdin)");
      }
    } else if (a == "--mode") {
      const std::string m = v;
      if (m == "realtime") {
        o.mode = TimeMode::REALTIME;
      } else if (m == "fast") {
        o.mode = TimeMode::FAST;
      } else if (m == "lockstep") {
        o.mode = TimeMode::LOCKSTEP;
      } else {
        die("bad --mode '" + m + "' (realtime, fast or lockstep)");
      }
    } else if (a == "--storage") {
      o.board.storage_path = v;
    } else if (a == "--trace") {
      o.trace_path = v;
    } else if (a == "--seconds") {
      o.limit_ns = static_cast<uint64_t>(std::llround(number("--seconds", v, 1e-6, 1e9) * 1e9));
    } else if (a == "--seed") {
      o.board.seed = static_cast<uint64_t>(number("--seed", v, 0.0, 9007199254740991.0));
    } else if (a == "--start-um") {
      p.start_mm = number("--start-um", v, 0.0, 20000.0) * 1e-3;
    } else if (a == "--load") {
      p.load_per_s = number("--load", v, 0.0, 1e6);
    } else if (a == "--load-rest-um") {
      p.load_rest_mm = number("--load-rest-um", v, 0.0, 20000.0) * 1e-3;
    } else if (a == "--vmax") {
      p.vmax_mm_s = number("--vmax", v, 0.01, 10000.0);
    } else if (a == "--dead-zone") {
      p.dead_zone = number("--dead-zone", v, 0.0, 0.99);
    } else if (a == "--tau-ms") {
      p.tau_s = number("--tau-ms", v, 0.0, 10000.0) * 1e-3;
    } else if (a == "--backlash-um") {
      p.backlash_mm = number("--backlash-um", v, 0.0, 5000.0) * 1e-3;
    } else if (a == "--noise-mv") {
      p.pot_noise_v = number("--noise-mv", v, 0.0, 1000.0) * 1e-3;
    } else if (a == "--open-mv") {
      p.open_v = number("--open-mv", v, -6000.0, 6000.0) * 1e-3;
    } else if (a == "--step-cpu-us") {
      o.board.step_cpu_ns = ns_of_us(number("--step-cpu-us", v, 0.0, 100000.0));
    } else if (a == "--loop-cpu-us") {
      o.board.loop_cpu_ns = ns_of_us(number("--loop-cpu-us", v, 0.0, 100000.0));
    } else if (a == "--byte-cpu-us") {
      o.board.byte_cpu_ns = ns_of_us(number("--byte-cpu-us", v, 0.0, 10000.0));
    } else if (a == "--idle-us") {
      o.board.idle_ns = ns_of_us(number("--idle-us", v, 0.1, 100000.0));
    } else if (a == "--i2c-gap-us") {
      o.board.i2c_gap_ns = static_cast<uint32_t>(ns_of_us(number("--i2c-gap-us", v, 0.0, 100000.0)));
    } else {
      fputs(kUsage, stderr);
      die("unknown option '" + a + "'");
    }
  }
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  sim_set_program("deltahand_sim");
  const HarnessOptions o = parse_args(argc, argv);
  // Only the banner and stdin-mode replies go to the real stdout.
  const int out_fd = dup(STDOUT_FILENO);
  if (out_fd < 0 || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
    perror("deltahand_sim: dup");
    return kExitSetup;
  }
  sim_install_signals();
  try {
    tilde::sim::Harness h(o, out_fd);
    return h.run();
  } catch (const std::exception& e) {
    die(e.what());
  }
}
