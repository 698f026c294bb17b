// AdcBank: the three ADS1015s converting in parallel, against the chip models on the
// simulated bus, with the reference wiring (deltahand_feather/board_map.hpp).
#include <math.h>
#include <stdint.h>

#include <memory>
#include <vector>

#include "check.hpp"
#include "deltahand_feather/board_map.hpp"
#include "drivers/adc_bank.hpp"
#include "models/ads1015_model.hpp"
#include "models/sim_i2c_bus.hpp"

using tilde::drivers::AdcBank;
using tilde::drivers::kAdcChips;
using tilde::drivers::kAdcJoints;
using tilde::hal::I2cStatus;
using tilde::sim::Ads1015Model;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;
namespace board = tilde::board;

namespace {

using Bytes = std::vector<uint8_t>;

constexpr uint64_t kPeriodNs = 303030;  // 3300 SPS
constexpr uint64_t kWakeNs = 25000;

int joint_of(uint8_t chip, uint8_t input) {
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    if (board::kAdcMap[j].chip == chip && board::kAdcMap[j].input == input) {
      return j;
    }
  }
  return -1;
}

int16_t counts_of(double v) { return static_cast<int16_t>(lround(v / 0.002)); }  // FS_4096

struct Sample {
  uint8_t chip;
  uint8_t input;
  uint64_t t_ns;
  double volts;
};

struct Rig {
  SimClock clock;
  SimI2cBus bus{clock};
  // Volts on joint j's potentiometer at time t: distinct per joint, and rising with
  // time when `drift` is set, so a stale result can be told from a fresh one.
  bool drift = false;
  std::vector<Sample> samples;  // every conversion, as the models sampled it
  std::vector<std::unique_ptr<Ads1015Model>> models;
  AdcBank bank{bus, board::kAdcAddr, board::kAdcMap};

  Rig() {
    for (uint8_t c = 0; c < kAdcChips; ++c) {
      models.emplace_back(new Ads1015Model([this, c](uint8_t input, uint64_t t) {
        const int j = joint_of(c, input);
        const double v = 0.2 + 0.25 * j + (drift ? static_cast<double>(t) * 1e-7 : 0.0);  // 0.1 V/ms
        samples.push_back(Sample{c, input, t, v});
        return v;
      }));
      bus.attach(board::kAdcAddr[c], models.back().get());
    }
  }

  static double volts(int j) { return 0.2 + 0.25 * j; }

  // One whole cycle, the loop idling 1 us whenever the bank is WAITING. Returns its ns.
  uint64_t cycle() {
    const uint64_t t0 = clock.now_ns();
    bank.start_cycle(clock.now_us());
    for (int guard = 0; guard < 100000 && !bank.done(); ++guard) {
      if (bank.step(clock.now_us()) == AdcBank::Step::WAITING) {
        clock.advance(1000);
      }
    }
    return clock.now_ns() - t0;
  }

  // The value each joint's latest conversion sampled.
  bool last_sample(int j, Sample& out) const {
    for (auto it = samples.rbegin(); it != samples.rend(); ++it) {
      if (joint_of(it->chip, it->input) == j) {
        out = *it;
        return true;
      }
    }
    return false;
  }
};

}  // namespace

TEST_CASE("adc bank: a full cycle reads all 12 joints through the reference map") {
  Rig rig;
  CHECK(rig.bank.done());
  CHECK(rig.bank.step(0) == AdcBank::Step::IDLE);
  rig.cycle();
  REQUIRE(rig.bank.done());
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF);
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    CHECK(rig.bank.valid(j));
    CHECK_EQ(rig.bank.counts(j), counts_of(Rig::volts(j)));
    CHECK_EQ(rig.bank.counts(j), 100 + 125 * j);
  }
  CHECK_EQ(rig.bank.transactions(), 24);
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    CHECK_EQ(rig.bank.chip_failures(c), 0);
    CHECK_EQ(rig.models[c]->conversions(), 4U);
    CHECK_EQ(rig.models[c]->stale_reads(), 0U);
  }
  CHECK(rig.bank.step(rig.clock.now_us()) == AdcBank::Step::IDLE);
}

TEST_CASE("adc bank: the exact transactions of a cycle: starts on all chips, then read + restart per chip") {
  Rig rig;
  rig.bus.set_logging(true);
  rig.cycle();
  const auto& log = rig.bus.log();
  REQUIRE_EQ(log.size(), 24U);
  // Expected: S48 S49 S4A, 3 x (R48 S48 R49 S49 R4A S4A), R48 R49 R4A. Chip c's k-th
  // conversion is input k (its queue is its joints in joint order, wired to inputs 0..3).
  struct Op {
    uint8_t chip;
    bool read;
    uint8_t input;
  };
  std::vector<Op> expect;
  for (uint8_t c = 0; c < 3; ++c) {
    expect.push_back(Op{c, false, 0});
  }
  for (uint8_t k = 1; k < 4; ++k) {
    for (uint8_t c = 0; c < 3; ++c) {
      expect.push_back(Op{c, true, 0});
      expect.push_back(Op{c, false, k});
    }
  }
  for (uint8_t c = 0; c < 3; ++c) {
    expect.push_back(Op{c, true, 0});
  }
  for (size_t i = 0; i < log.size(); ++i) {
    CHECK_EQ(log[i].addr, board::kAdcAddr[expect[i].chip]);
    CHECK_EQ(log[i].is_read, expect[i].read);
    CHECK(log[i].status == I2cStatus::OK);
    if (expect[i].read) {
      CHECK(log[i].written == Bytes({0x00}));
      CHECK_EQ(log[i].read.size(), 2U);
    } else {
      CHECK(log[i].written == Bytes({0x01, static_cast<uint8_t>(0xC3 + 0x10 * expect[i].input), 0xC3}));
    }
  }
  // The first start: AIN0 at 3300 SPS, FS_4096.
  CHECK(log[0].written == Bytes({0x01, 0xC3, 0xC3}));
}

TEST_CASE("adc bank: the chips convert in parallel, and the cycle takes 2.9 ms at 400 kHz") {
  Rig rig;
  rig.bus.set_logging(true);
  const uint64_t ns = rig.cycle();
  REQUIRE_EQ(rig.samples.size(), 12U);
  // The first conversion of each chip: all three in flight at the same time.
  uint64_t latest_start = 0;
  uint64_t earliest_end = UINT64_MAX;
  for (uint8_t c = 0; c < 3; ++c) {
    const Sample& s = rig.samples[c];
    CHECK_EQ(s.chip, c);
    latest_start = s.t_ns > latest_start ? s.t_ns : latest_start;
    const uint64_t end = s.t_ns + kPeriodNs + kWakeNs;
    earliest_end = end < earliest_end ? end : earliest_end;
  }
  CHECK_LT(latest_start, earliest_end);
  // Every conversion is under way while other chips are served: between a chip's start
  // and its read there is traffic to the other chips.
  const auto& log = rig.bus.log();
  REQUIRE_EQ(log.size(), 24U);
  for (size_t i = 0; i < log.size(); ++i) {
    if (log[i].is_read) {
      continue;
    }
    size_t k = i + 1;
    int others = 0;
    while (k < log.size() && log[k].addr != log[i].addr) {
      ++others;
      ++k;
    }
    REQUIRE(k < log.size());
    CHECK(log[k].is_read);
    CHECK_GE(others, 2);
  }
  // The bus carries 12 starts and 12 reads: 12 * (96.3 + 121.3) us.
  CHECK_EQ(rig.bus.busy_ns(), 12U * (96300U + 121300U));
  CHECK_EQ(rig.bus.transactions(), 24U);
  // Derivation (1 us idle steps; every conversion timed from the step after its start,
  // ready 359 us later): starts end at 96.3, 192.6, 288.9 us; the first read waits until
  // 455.9 us; then the bus is the bottleneck (3 x 217.6 us a round > 359 us) until the
  // last round: R48 ends 2535.6, R49 waits until 2555.6 and R4A until 2773.9, ending at
  // 2895.2 us. A serial schedule would need 12 x (359 + 217.6) = 6919 us.
  CHECK_EQ(ns, 2895200U);
}

TEST_CASE("adc bank: no read before the conversion is done: every value is its own conversion's sample") {
  Rig rig;
  rig.drift = true;  // inputs rise 50 counts per ms: a stale or early value would show
  for (int cycle = 0; cycle < 3; ++cycle) {
    rig.samples.clear();
    rig.cycle();
    REQUIRE_EQ(rig.samples.size(), 12U);
    for (uint8_t j = 0; j < kAdcJoints; ++j) {
      Sample s{};
      REQUIRE(rig.last_sample(j, s));
      CHECK(rig.bank.valid(j));
      CHECK_EQ(rig.bank.counts(j), counts_of(s.volts));
    }
  }
  for (uint8_t c = 0; c < 3; ++c) {
    CHECK_EQ(rig.models[c]->stale_reads(), 0U);
  }
}

TEST_CASE("adc bank: a chip 10 % slow is still read after its conversion; 60 % slow is caught") {
  {
    Rig rig;
    rig.drift = true;
    for (auto& m : rig.models) {
      m->set_rate_factor(1.1);  // the datasheet's worst case
    }
    rig.cycle();
    for (uint8_t c = 0; c < 3; ++c) {
      CHECK_EQ(rig.models[c]->stale_reads(), 0U);
    }
    for (uint8_t j = 0; j < kAdcJoints; ++j) {
      Sample s{};
      REQUIRE(rig.last_sample(j, s));
      CHECK_EQ(rig.bank.counts(j), counts_of(s.volts));
    }
  }
  {
    // The check above can fail: a chip far out of spec gives stale reads that the
    // model counts, and values that are not their own conversion's.
    Rig rig;
    rig.drift = true;
    rig.models[0]->set_rate_factor(1.6);
    rig.cycle();
    CHECK_GT(rig.models[0]->stale_reads(), 0U);
    int wrong = 0;
    for (uint8_t j = 0; j < kAdcJoints; ++j) {
      Sample s{};
      REQUIRE(rig.last_sample(j, s));
      wrong += rig.bank.counts(j) != counts_of(s.volts) ? 1 : 0;
    }
    CHECK_GT(wrong, 0);
  }
}

TEST_CASE("adc bank: results change only when a cycle ends") {
  Rig rig;
  rig.cycle();
  const int16_t before = rig.bank.counts(4);
  rig.drift = true;
  rig.clock.advance(10000000);  // +1 V on every input
  rig.bank.start_cycle(rig.clock.now_us());
  CHECK_FALSE(rig.bank.done());
  int steps = 0;
  while (rig.bus.transactions() < 24U + 12U) {  // half the next cycle
    if (rig.bank.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);
    }
    ++steps;
  }
  CHECK_EQ(rig.bank.counts(4), before);
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF);
  CHECK_EQ(rig.bank.transactions(), 24);
  while (!rig.bank.done()) {
    if (rig.bank.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);
    }
  }
  CHECK_GT(rig.bank.counts(4), before + 400);
}

TEST_CASE("adc bank: a chip that disappears: its joints invalid, failures counted, one transaction, recovery") {
  Rig rig;
  rig.bus.set_logging(true);
  rig.bus.set_present(board::kAdcAddr[1], false);
  const uint16_t chip1 = (1U << 2) | (1U << 3) | (1U << 8) | (1U << 9);
  for (uint8_t n = 1; n <= 3; ++n) {
    rig.bus.clear_log();
    rig.cycle();
    REQUIRE(rig.bank.done());
    CHECK_EQ(rig.bank.valid_mask(), 0x0FFF & ~chip1);
    CHECK_EQ(rig.bank.chip_failures(0), 0);
    CHECK_EQ(rig.bank.chip_failures(1), n);
    CHECK_EQ(rig.bank.chip_failures(2), 0);
    CHECK(rig.bank.last_error(1) == I2cStatus::NACK_ADDR);
    CHECK_EQ(rig.bank.transactions(), 17);  // 8 + 8 + the failed start
    int to_chip1 = 0;
    for (const auto& r : rig.bus.log()) {
      to_chip1 += r.addr == board::kAdcAddr[1] ? 1 : 0;
    }
    CHECK_EQ(to_chip1, 1);
    for (uint8_t j = 0; j < kAdcJoints; ++j) {
      if ((chip1 & (1U << j)) == 0U) {
        CHECK_EQ(rig.bank.counts(j), counts_of(Rig::volts(j)));
      }
    }
  }
  rig.bus.set_present(board::kAdcAddr[1], true);
  rig.cycle();
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF);
  CHECK_EQ(rig.bank.chip_failures(1), 0);
  CHECK_EQ(rig.bank.counts(2), counts_of(Rig::volts(2)));
  CHECK_EQ(rig.bank.transactions(), 24);
}

TEST_CASE("adc bank: a chip lost mid-cycle: all its joints invalid, even those already read") {
  Rig rig;
  rig.bus.set_logging(true);
  rig.bank.start_cycle(rig.clock.now_us());
  // Run until chip 1 (0x49) has been read once, then unplug it.
  auto reads_of_chip1 = [&]() {
    int n = 0;
    for (const auto& r : rig.bus.log()) {
      n += (r.addr == board::kAdcAddr[1] && r.is_read && r.status == I2cStatus::OK) ? 1 : 0;
    }
    return n;
  };
  while (reads_of_chip1() < 1) {
    if (rig.bank.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);
    }
  }
  rig.bus.set_present(board::kAdcAddr[1], false);
  const size_t at = rig.bus.log().size();
  while (!rig.bank.done()) {
    if (rig.bank.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);
    }
  }
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF & ~((1U << 2) | (1U << 3) | (1U << 8) | (1U << 9)));
  CHECK_EQ(rig.bank.chip_failures(1), 1);
  int after = 0;
  for (size_t i = at; i < rig.bus.log().size(); ++i) {
    after += rig.bus.log()[i].addr == board::kAdcAddr[1] ? 1 : 0;
  }
  CHECK_EQ(after, 1);  // the failed transaction, then nothing
}

TEST_CASE("adc bank: micros() wrapping in the middle of a cycle changes nothing") {
  Rig rig;
  rig.clock.set((static_cast<uint64_t>(UINT32_MAX) + 1U - 1500U) * 1000U);  // wraps 1.5 ms in
  const uint32_t t0 = rig.clock.now_us();
  const uint64_t ns = rig.cycle();
  CHECK_LT(rig.clock.now_us(), t0);  // it did wrap
  CHECK_EQ(ns, 2895200U);
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF);
  CHECK_EQ(rig.bank.transactions(), 24);
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    CHECK_EQ(rig.bank.counts(j), counts_of(Rig::volts(j)));
  }
  for (uint8_t c = 0; c < 3; ++c) {
    CHECK_EQ(rig.models[c]->stale_reads(), 0U);
  }
}

TEST_CASE("adc bank: a cycle abandoned by start_cycle(): conversions in flight are waited out, no stale read") {
  Rig rig;
  rig.drift = true;
  rig.bus.set_logging(true);
  rig.bank.start_cycle(rig.clock.now_us());
  // S48 S49 S4A R48 S48: chip 0's second conversion is in flight, the others' first.
  while (rig.bus.transactions() < 5U) {
    if (rig.bank.step(rig.clock.now_us()) == AdcBank::Step::WAITING) {
      rig.clock.advance(1000);
    }
  }
  CHECK_FALSE(rig.bank.done());
  rig.cycle();  // start_cycle() again, then the whole cycle
  REQUIRE(rig.bank.done());
  CHECK_EQ(rig.bank.valid_mask(), 0x0FFF);
  CHECK_EQ(rig.bank.transactions(), 24);
  for (uint8_t c = 0; c < 3; ++c) {
    CHECK_EQ(rig.models[c]->stale_reads(), 0U);
    CHECK_EQ(rig.models[c]->conversions(), c == 0 ? 6U : 5U);  // 2 or 1 abandoned + 4
  }
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    Sample s{};
    REQUIRE(rig.last_sample(j, s));
    CHECK_EQ(rig.bank.counts(j), counts_of(s.volts));
  }
}
