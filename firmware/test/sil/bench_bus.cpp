// The DeltaHand's I2C budget: the real AdcBank and MotorBank against the chip models on
// the simulated bus at 400 kHz, with the reference wiring, over many control cycles.
//
//   worst:   every motor's effort changes every cycle (sizes alternate so both PWM OFF
//            bytes change, and 3 of the 12 motors reverse each cycle)
//   typical: efforts change on half the joints (small steps, no reversals)
//   idle:    no changes (the ADC cycle alone)
//
// Per cycle: bus time of the ADC part (12 starts + 12 reads) and of the motor part
// (the changed PCA9685 registers, and the health check: a MODE1 read every
// MotorBank::kCheckSteps cycles), transactions, bytes (address bytes included). The
// bus-bound rate is 1e6 / total bus us. The rate the firmware's own schedule reaches
// (conversion waits, CPU time, serial traffic included) is deltahand.control_hz, measured
// on the App itself in the virtual DeltaHand (bench/deltahand.py).
//
// Prints `# ...` lines for people and `BENCH <name> <value> <unit>` lines for tools.
//   tilde_bench_bus [clock_hz]   another bus clock (default 400000); names get no suffix
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <memory>
#include <vector>

#include "control/motor_output.hpp"
#include "deltahand_feather/board_map.hpp"
#include "drivers/adc_bank.hpp"
#include "drivers/motor_bank.hpp"
#include "models/ads1015_model.hpp"
#include "models/pca9685_model.hpp"
#include "models/sim_i2c_bus.hpp"

using tilde::control::MotorCommand;
using tilde::drivers::AdcBank;
using tilde::drivers::kAdcChips;
using tilde::drivers::kMotorBoards;
using tilde::drivers::kMotors;
using tilde::drivers::MotorBank;
using tilde::sim::Ads1015Model;
using tilde::sim::I2cRecord;
using tilde::sim::Pca9685Model;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;
namespace board = tilde::board;

namespace {

constexpr int kCycles = 2000;
constexpr int kWarmup = 10;
constexpr double kPeriod250Us = 4000.0;

enum class Scenario { WORST, TYPICAL, IDLE };

struct Tally {
  uint64_t ns = 0;
  uint64_t transactions = 0;
  uint64_t bytes = 0;
};

struct Totals {
  Tally adc, motor;
  uint64_t max_total_ns = 0;
  bool ok = true;
};

uint64_t record_bytes(const I2cRecord& r) {
  if (r.status == tilde::hal::I2cStatus::NACK_ADDR) {
    return 1;
  }
  uint64_t n = 0;
  if (!r.is_read || !r.written.empty()) {
    n += 1 + r.written.size();
  }
  if (r.is_read) {
    n += 1 + r.read.size();
  }
  return n;
}

bool is_adc(uint8_t addr) {
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    if (board::kAdcAddr[c] == addr) {
      return true;
    }
  }
  return false;
}

// The command of control step k.
void make_command(Scenario s, int k, MotorCommand& c) {
  c.enabled = 0x0FFF;
  c.mode = tilde::proto::Mode::POSITION;
  for (uint8_t j = 0; j < kMotors; ++j) {
    int e = 0;
    switch (s) {
      case Scenario::WORST: {
        // 300 / 700 permille: duty 1228 (0x4CC) / 2867 (0xB33): both OFF bytes change.
        const int mag = ((k + j) % 2 == 0) ? 300 : 700;
        // Each motor reverses every 4th cycle, 3 of the 12 in any one cycle.
        const bool neg = ((k + j) / 4) % 2 == 1;
        e = neg ? -mag : mag;
        break;
      }
      case Scenario::TYPICAL: {
        // Even joints track (a small step every cycle, a triangle 200..600); odd joints hold.
        const int tri = k % 80 < 40 ? k % 80 : 80 - k % 80;
        e = (j % 2 == 0) ? 200 + 10 * tri + j : 400 + j;
        break;
      }
      case Scenario::IDLE:
        e = 400 + 20 * j;
        break;
    }
    c.effort[j] = static_cast<int16_t>(e);
    c.target_um[j] = 0;
  }
}

tilde::drivers::BusTiming g_timing;

struct Rig {
  SimClock clock;
  SimI2cBus bus{clock, g_timing};
  std::vector<std::unique_ptr<Ads1015Model>> adcs;
  Pca9685Model pwm[kMotorBoards];
  AdcBank adc{bus, board::kAdcAddr, board::kAdcMap};
  MotorBank motors{bus, board::kMotorAddr, board::kMotorMap};

  Rig() {
    for (uint8_t c = 0; c < kAdcChips; ++c) {
      adcs.emplace_back(new Ads1015Model([c](uint8_t input, uint64_t) { return 0.5 + 0.6 * c + 0.1 * input; }));
      bus.attach(board::kAdcAddr[c], adcs.back().get());
    }
    for (uint8_t b = 0; b < kMotorBoards; ++b) {
      bus.attach(board::kMotorAddr[b], &pwm[b]);
    }
  }
};

Totals run(Scenario s) {
  Rig rig;
  if (rig.motors.begin(board::kPwmHz) != 0U) {
    fprintf(stderr, "bench_bus: motor begin failed\n");
  }
  rig.bus.set_logging(true);
  Totals t;
  MotorCommand cmd{};
  make_command(s, 0, cmd);
  rig.motors.write(cmd);
  // Cycles back to back: motor changes first, else the ADC schedule; a new command
  // when the ADC cycle ends, and the next cycle at once. Only bus time is counted.
  rig.adc.start_cycle(rig.clock.now_us());
  int k = 0;
  rig.bus.clear_log();
  while (k < kWarmup + kCycles) {
    if (rig.motors.flush_pending()) {
      rig.motors.flush_step();
    } else if (rig.adc.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);  // the loop idles 1 us
    }
    if (!rig.adc.done()) {
      continue;
    }
    // The cycle ended: account it, run the control step, start the next.
    if (k >= kWarmup) {
      uint64_t total = 0;
      for (const I2cRecord& r : rig.bus.log()) {
        Tally& tl = is_adc(r.addr) ? t.adc : t.motor;
        const uint64_t d = r.t_end_ns - r.t_start_ns;
        tl.ns += d;
        tl.transactions += 1;
        tl.bytes += record_bytes(r);
        total += d;
      }
      t.max_total_ns = total > t.max_total_ns ? total : t.max_total_ns;
      if (rig.adc.valid_mask() != 0x0FFF) {
        fprintf(stderr, "bench_bus: invalid joints in cycle %d\n", k);
        t.ok = false;
      }
    }
    rig.bus.clear_log();
    ++k;
    make_command(s, k, cmd);
    rig.motors.write(cmd);
    rig.adc.start_cycle(rig.clock.now_us());
  }
  // The bridges must show the last command once it is flushed.
  while (rig.motors.flush_step()) {
  }
  for (uint8_t j = 0; j < kMotors; ++j) {
    const auto& mp = board::kMotorMap[j];
    const int e = cmd.effort[j];
    const int m = e < 0 ? -e : e;
    const double want = (e < 0 ? -1.0 : 1.0) * static_cast<double>(m * 4096 / 1000) / 4096.0;
    if (rig.pwm[mp.board].motor_drive(mp.port) != want) {
      fprintf(stderr, "bench_bus: joint %u drives %f, commanded %f\n", j, rig.pwm[mp.board].motor_drive(mp.port), want);
      t.ok = false;
    }
  }
  return t;
}

bool report(const char* name, const Totals& t) {
  const double n = kCycles;
  const double adc_us = static_cast<double>(t.adc.ns) / n / 1000.0;
  const double motor_us = static_cast<double>(t.motor.ns) / n / 1000.0;
  const double total_us = adc_us + motor_us;
  const double tx_adc = static_cast<double>(t.adc.transactions) / n;
  const double tx_motor = static_cast<double>(t.motor.transactions) / n;
  const double by_adc = static_cast<double>(t.adc.bytes) / n;
  const double by_motor = static_cast<double>(t.motor.bytes) / n;
  printf("# %s: bus per cycle: ADC %.1f us (%.1f transactions, %.1f bytes), motors %.1f us (%.1f, %.1f),"
         " total %.1f us (max %.1f), %.1f transactions, %.1f bytes\n",
         name, adc_us, tx_adc, by_adc, motor_us, tx_motor, by_motor, total_us,
         static_cast<double>(t.max_total_ns) / 1000.0, tx_adc + tx_motor, by_adc + by_motor);
  printf("# %s: bus-bound rate %.0f Hz; at 250 Hz the bus is busy %.2f ms of %.2f ms (%.1f %%)\n", name,
         1e6 / total_us, total_us / 1000.0, kPeriod250Us / 1000.0, 100.0 * total_us / kPeriod250Us);
  printf("BENCH deltahand.bus_adc_us_%s %.1f us\n", name, adc_us);
  printf("BENCH deltahand.bus_motor_us_%s %.1f us\n", name, motor_us);
  printf("BENCH deltahand.bus_cycle_us_%s %.1f us\n", name, total_us);
  printf("BENCH deltahand.bus_transactions_%s %.1f\n", name, tx_adc + tx_motor);
  printf("BENCH deltahand.bus_bytes_%s %.1f bytes\n", name, by_adc + by_motor);
  printf("BENCH deltahand.bus_rate_hz_%s %.0f Hz\n", name, 1e6 / total_us);
  printf("BENCH deltahand.bus_busy_250hz_pct_%s %.1f %%\n", name, 100.0 * total_us / kPeriod250Us);
  return t.ok;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1) {
    g_timing.clock_hz = static_cast<uint32_t>(strtoul(argv[1], nullptr, 10));
    if (g_timing.clock_hz == 0U) {
      fprintf(stderr, "usage: %s [clock_hz]\n", argv[0]);
      return 2;
    }
    if (g_timing.clock_hz > 400000U) {
      g_timing.tbuf_ns = 500;  // Fm+
    }
  }
  printf("# DeltaHand I2C bus at %.0f kHz (tBUF %.1f us, no master gap), ADS1015 at 3300 SPS, %d cycles\n",
         g_timing.clock_hz / 1000.0, g_timing.tbuf_ns / 1000.0, kCycles);
  bool ok = report("worst", run(Scenario::WORST));
  ok = report("typical", run(Scenario::TYPICAL)) && ok;
  ok = report("idle", run(Scenario::IDLE)) && ok;
  return ok ? 0 : 1;
}
