// PCA9685 driver against the register-level model: the begin sequence, and that only
// changed registers go on the bus (exact bytes), the merge and run-length rules.
#include <stdint.h>

#include <vector>

#include "check.hpp"
#include "drivers/pca9685.hpp"
#include "models/pca9685_model.hpp"
#include "models/sim_i2c_bus.hpp"
#include "test_util.hpp"

using tilde::drivers::Pca9685;
using tilde::hal::I2cStatus;
using tilde::sim::Pca9685Model;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;

namespace {

using Bytes = std::vector<uint8_t>;

struct Rig {
  SimClock clock;
  SimI2cBus bus{clock};
  Pca9685Model model;
  Pca9685 pca{bus, 0x60};
  Rig() {
    bus.attach(0x60, &model);
    bus.set_logging(true);
  }
  // Flushes until clean; returns the number of transactions.
  int flush_all() {
    int n = 0;
    while (pca.dirty() && n < 100) {
      bool sent = false;
      if (pca.flush_step(sent) != I2cStatus::OK) {
        return -1;
      }
      n += sent ? 1 : 0;
    }
    return n;
  }
  // The chip's LED registers equal the driver's shadow.
  bool synced() const {
    for (uint8_t i = 0; i < Pca9685::kLedBytes; ++i) {
      if (model.reg(static_cast<uint8_t>(Pca9685::kRegLed0 + i)) != pca.shadow()[i]) {
        return false;
      }
    }
    return true;
  }
};

Bytes full_off_run(uint8_t first_byte, uint8_t n) {
  Bytes b;
  b.push_back(static_cast<uint8_t>(Pca9685::kRegLed0 + first_byte));
  for (uint8_t i = first_byte; i < first_byte + n; ++i) {
    b.push_back((i & 3U) == 3U ? 0x10 : 0x00);
  }
  return b;
}

}  // namespace

TEST_CASE("pca9685: begin(1600): all off, sleep + AI, prescaler 3, totem pole, LEDs off asleep, wake, MODE1 read") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  const auto& log = rig.bus.log();
  REQUIRE_EQ(log.size(), 9U);
  CHECK(log[0].written == Bytes({0xFD, 0x10}));  // ALL_LED_OFF_H full off: one byte, any AI
  CHECK(log[1].written == Bytes({0x00, 0x30}));  // MODE1 = SLEEP | AI
  CHECK(log[2].written == Bytes({0xFE, 0x03}));  // PRE_SCALE = round(25e6 / (4096 * 1600)) - 1
  CHECK(log[3].written == Bytes({0x01, 0x04}));  // MODE2 = OUTDRV
  CHECK(log[4].written == full_off_run(0, 30));   // LED0_ON_L .. LED7_ON_H, still asleep
  CHECK(log[5].written == full_off_run(30, 30));  // LED7_OFF_L .. LED14_OFF_H
  CHECK(log[6].written == full_off_run(60, 4));   // LED15
  CHECK(log[7].written == Bytes({0x00, 0x20}));  // MODE1 = AI: awake
  CHECK(log[8].written == Bytes({0x00}));        // MODE1 read back
  CHECK(log[8].read == Bytes({0x20}));
  CHECK(log[8].is_read);
  CHECK_EQ(log[4].written.size(), 31U);
  CHECK_EQ(log[5].written[0], 0x24);
  CHECK_EQ(log[6].written[0], 0x42);
  for (size_t i = 0; i < log.size(); ++i) {
    CHECK_EQ(log[i].addr, 0x60);
    CHECK_EQ(log[i].is_read, i == 8U);
  }
  CHECK_EQ(rig.pca.mode1(), 0x20);
  CHECK_EQ(rig.model.reg(0xFE), 3);
  CHECK_EQ(rig.model.reg(0x00), 0x20);
  CHECK_EQ(rig.model.reg(0x01), 0x04);
  CHECK_FALSE(rig.model.asleep());
  for (uint8_t ch = 0; ch < 16; ++ch) {
    CHECK_EQ(rig.model.duty(ch), 0);
  }
  CHECK(rig.synced());
  CHECK_FALSE(rig.pca.dirty());
  bool sent = true;
  CHECK(rig.pca.flush_step(sent) == I2cStatus::OK);
  CHECK_FALSE(sent);
  CHECK_EQ(rig.bus.log().size(), 9U);
}

TEST_CASE("pca9685: a chip back from a power-on reset is told by MODE1, and set up again from there") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  rig.pca.set_duty(8, 2048);
  rig.pca.set_level(10, true);
  REQUIRE_EQ(rig.flush_all(), 2);
  REQUIRE_EQ(rig.model.duty(8), 2048);
  REQUIRE(rig.pca.read_mode1() == I2cStatus::OK);
  CHECK(Pca9685::set_up(rig.pca.mode1()));
  CHECK(Pca9685::set_up(0xA0));  // RESTART is no sign of a reset

  // Off: every transfer NACKs; on again: the power-on state.
  rig.model.set_powered(false);
  CHECK_EQ(rig.model.duty(8), 0);
  CHECK(rig.pca.read_mode1() == I2cStatus::NACK_ADDR);
  rig.model.set_powered(true);
  CHECK(rig.model.asleep());
  CHECK_EQ(rig.model.reg(0x00), 0x11);
  CHECK_EQ(rig.model.reg(0xFE), 0x1E);
  for (uint8_t ch = 0; ch < 16; ++ch) {
    CHECK_EQ(rig.model.reg(static_cast<uint8_t>(0x09 + 4 * ch)), 0x10);  // full off
  }
  // The writes go on, into a chip asleep (nothing driven) with AI off: a run lands in
  // its first register. LED8_OFF_H 0x10 -> 0x08 (duty 2048 from full off) is a single
  // byte and lands: once awake, that channel would run at 50 %.
  rig.pca.set_duty(8, 0);
  bool sent = false;
  REQUIRE(rig.pca.flush_step(sent) == I2cStatus::OK);
  CHECK_EQ(rig.model.reg(0x29), 0x10);
  rig.pca.set_duty(8, 2048);
  REQUIRE(rig.pca.flush_step(sent) == I2cStatus::OK);
  CHECK_EQ(rig.model.reg(0x29), 0x08);
  CHECK_EQ(rig.model.duty(8), 0);
  REQUIRE(rig.pca.read_mode1() == I2cStatus::OK);
  CHECK_EQ(rig.pca.mode1(), 0x11);
  CHECK_FALSE(Pca9685::set_up(rig.pca.mode1()));

  // Set up again, one transaction per step, and no output on at any step (the LED
  // registers are written before the wake).
  rig.bus.clear_log();
  rig.pca.start_setup(1600);
  Pca9685::Setup r = Pca9685::Setup::BUSY;
  int steps = 0;
  while (r == Pca9685::Setup::BUSY && steps < 20) {
    r = rig.pca.setup_step();
    ++steps;
    REQUIRE_EQ(rig.bus.log().size(), static_cast<size_t>(steps));
    for (uint8_t ch = 0; ch < 16; ++ch) {
      CHECK_EQ(rig.model.duty(ch), 0);
    }
  }
  CHECK(r == Pca9685::Setup::DONE);
  CHECK_EQ(steps, 9);
  CHECK_EQ(rig.model.reg(0x00), 0x20);
  CHECK_EQ(rig.model.reg(0x01), 0x04);
  CHECK_EQ(rig.model.reg(0xFE), 3);
  CHECK(rig.synced());
  // Driving works again, as set.
  rig.pca.set_duty(8, 2048);
  rig.flush_all();
  CHECK_EQ(rig.model.duty(8), 2048);
  CHECK_EQ(rig.model.duty(9), 0);
}

TEST_CASE("pca9685: the prescaler: round(25 MHz / (4096 f)) - 1 within 3..255") {
  const struct {
    uint16_t hz;
    uint8_t pre;
  } cases[] = {{1600, 3}, {5000, 3}, {1000, 5}, {200, 30}, {50, 121}, {24, 253}, {10, 255}, {0, 255}};
  for (const auto& k : cases) {
    Rig rig;
    REQUIRE(rig.pca.begin(k.hz));
    CHECK_EQ(rig.bus.log()[2].written[1], k.pre);
    CHECK_EQ(rig.model.reg(0xFE), k.pre);
  }
}

TEST_CASE("pca9685: a changed duty sends only its changed bytes") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  rig.bus.clear_log();
  // Channel 8 from full off (00 00 00 10) to 2000 (00 00 D0 07): OFF_L and OFF_H.
  rig.pca.set_duty(8, 2000);
  CHECK(rig.pca.dirty());
  CHECK_EQ(rig.flush_all(), 1);
  REQUIRE_EQ(rig.bus.log().size(), 1U);
  CHECK(rig.bus.log()[0].written == Bytes({0x28, 0xD0, 0x07}));  // LED8_OFF_L = 0x06 + 32 + 2
  CHECK_EQ(rig.model.duty(8), 2000);
  // 2000 -> 2001: OFF_L only.
  rig.pca.set_duty(8, 2001);
  CHECK_EQ(rig.flush_all(), 1);
  CHECK(rig.bus.log()[1].written == Bytes({0x28, 0xD1}));
  CHECK_EQ(rig.model.duty(8), 2001);
  // The same value again: nothing.
  rig.pca.set_duty(8, 2001);
  CHECK_FALSE(rig.pca.dirty());
  // Full on from full off: ON_H and OFF_H change, OFF_L between them goes along.
  rig.pca.set_duty(3, Pca9685::kFull);
  CHECK_EQ(rig.flush_all(), 1);
  CHECK(rig.bus.log()[2].written == Bytes({0x13, 0x10, 0x00, 0x00}));  // LED3_ON_H = 0x06 + 12 + 1
  CHECK_EQ(rig.model.duty(3), 4096);
  // Low as a level: ON_H keeps its full-on bit, OFF_H's full-off bit wins: one byte.
  rig.pca.set_level(3, false);
  CHECK_EQ(rig.flush_all(), 1);
  CHECK(rig.bus.log()[3].written == Bytes({0x15, 0x10}));  // LED3_OFF_H
  CHECK_EQ(rig.model.duty(3), 0);
  CHECK(rig.synced());
}

TEST_CASE("pca9685: runs merge over at most kMergeGap clean bytes, lowest run first") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  for (uint8_t ch = 0; ch < 4; ++ch) {
    rig.pca.set_duty(ch, 0x100);  // 00 00 00 01
  }
  REQUIRE(rig.flush_all() >= 1);
  rig.bus.clear_log();
  // Dirty bytes 2 (LED0_OFF_L) and 5 (LED1_ON_H): 2 clean bytes between -> one write.
  rig.pca.set_duty(0, 0x101);
  rig.pca.set_duty(1, Pca9685::kFull);  // 00 10 00 00: bytes 5 and 7 change
  CHECK_EQ(rig.flush_all(), 1);
  REQUIRE_EQ(rig.bus.log().size(), 1U);
  CHECK(rig.bus.log()[0].written == Bytes({0x08, 0x01, 0x01, 0x00, 0x10, 0x00, 0x00}));
  rig.bus.clear_log();
  // Dirty bytes 10 (LED2_OFF_L) and 14 (LED3_OFF_L): 3 clean bytes -> two writes.
  rig.pca.set_duty(2, 0x102);
  rig.pca.set_duty(3, 0x103);
  CHECK_EQ(rig.flush_all(), 2);
  REQUIRE_EQ(rig.bus.log().size(), 2U);
  CHECK(rig.bus.log()[0].written == Bytes({0x10, 0x02}));
  CHECK(rig.bus.log()[1].written == Bytes({0x14, 0x03}));
  CHECK(rig.synced());
  CHECK_EQ(rig.model.duty(0), 0x101);
  CHECK_EQ(rig.model.duty(1), 4096);
  CHECK_EQ(rig.model.duty(2), 0x102);
  CHECK_EQ(rig.model.duty(3), 0x103);
}

TEST_CASE("pca9685: a run stops at kMaxRun bytes; invalidate() rewrites all 64 LED bytes") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  rig.bus.clear_log();
  for (uint8_t ch = 0; ch < 16; ++ch) {
    rig.pca.set_duty(ch, static_cast<uint16_t>(0x201 + ch));  // 00 00 ch+1 02
  }
  // OFF_L and OFF_H of every channel: runs of 2 separated by 2 clean: all one run,
  // capped at 30 bytes: bytes 2..31, then 34..63.
  CHECK_EQ(rig.flush_all(), 2);
  REQUIRE_EQ(rig.bus.log().size(), 2U);
  CHECK_EQ(rig.bus.log()[0].written[0], 0x06 + 2);
  CHECK_EQ(rig.bus.log()[0].written.size(), 31U);
  CHECK_EQ(rig.bus.log()[1].written[0], 0x06 + 32 + 2);
  CHECK_EQ(rig.bus.log()[1].written.size(), 31U);
  CHECK(rig.synced());

  rig.bus.clear_log();
  rig.pca.invalidate();
  CHECK(rig.pca.dirty());
  CHECK_EQ(rig.flush_all(), 3);
  REQUIRE_EQ(rig.bus.log().size(), 3U);
  CHECK_EQ(rig.bus.log()[0].written[0], 0x06);
  CHECK_EQ(rig.bus.log()[0].written.size(), 31U);
  CHECK_EQ(rig.bus.log()[1].written[0], 0x24);
  CHECK_EQ(rig.bus.log()[1].written.size(), 31U);
  CHECK_EQ(rig.bus.log()[2].written[0], 0x42);
  CHECK_EQ(rig.bus.log()[2].written.size(), 5U);
  CHECK(rig.synced());
}

TEST_CASE("pca9685: a failed write stays dirty and is resent") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  rig.bus.clear_log();
  rig.pca.set_duty(15, 1234);
  rig.bus.set_present(0x60, false);
  bool sent = false;
  CHECK(rig.pca.flush_step(sent) == I2cStatus::NACK_ADDR);
  CHECK(sent);
  CHECK(rig.pca.dirty());
  rig.bus.set_present(0x60, true);
  CHECK(rig.pca.flush_step(sent) == I2cStatus::OK);
  CHECK_FALSE(rig.pca.dirty());
  REQUIRE_EQ(rig.bus.log().size(), 2U);
  CHECK(rig.bus.log()[0].written == rig.bus.log()[1].written);
  CHECK(rig.bus.log()[1].written == Bytes({0x44, 0xD2, 0x04}));  // LED15_OFF_L = 0x06 + 60 + 2
  CHECK_EQ(rig.model.duty(15), 1234);
}

TEST_CASE("pca9685: begin() stops at the first error (or a wrong MODE1) and says why; a later one succeeds") {
  Rig rig;
  rig.bus.set_present(0x60, false);
  CHECK_FALSE(rig.pca.begin(1600));
  CHECK(rig.pca.setup_error() == I2cStatus::NACK_ADDR);
  CHECK_EQ(rig.bus.log().size(), 1U);
  CHECK(rig.pca.dirty());
  CHECK(rig.pca.setup_step() == Pca9685::Setup::FAILED);  // over until started again
  CHECK_EQ(rig.bus.log().size(), 1U);
  rig.bus.set_present(0x60, true);
  CHECK(rig.pca.begin(1600));
  CHECK(rig.pca.setup_error() == I2cStatus::OK);
  CHECK(rig.synced());
  CHECK_FALSE(rig.model.asleep());

  // A chip that takes every byte but not its setup (here: a reset between the wake and
  // the read back): FAILED, with the byte read.
  rig.pca.start_setup(1600);
  for (int k = 0; k < 8; ++k) {
    REQUIRE(rig.pca.setup_step() == Pca9685::Setup::BUSY);
  }
  rig.model.set_powered(false);
  rig.model.set_powered(true);
  CHECK(rig.pca.setup_step() == Pca9685::Setup::FAILED);
  CHECK(rig.pca.setup_error() == I2cStatus::OK);
  CHECK_EQ(rig.pca.mode1(), 0x11);
}

TEST_CASE("pca9685: random duty changes: every write starts and ends on a changed byte, chip in sync") {
  Rig rig;
  REQUIRE(rig.pca.begin(1600));
  test_util::Rng rng(7);
  for (int round = 0; round < 300; ++round) {
    const int n = 1 + static_cast<int>(rng.next() % 6U);
    uint16_t want[16];
    for (uint8_t ch = 0; ch < 16; ++ch) {
      want[ch] = rig.model.duty(ch);
    }
    for (int k = 0; k < n; ++k) {
      const uint8_t ch = static_cast<uint8_t>(rng.next() % 16U);
      const uint32_t r = rng.next() % 8U;
      const uint16_t d = r == 0U ? 0 : (r == 1U ? Pca9685::kFull : static_cast<uint16_t>(1U + rng.next() % 4095U));
      rig.pca.set_duty(ch, d);
      want[ch] = d;
    }
    while (rig.pca.dirty()) {
      uint8_t before[64];
      for (uint8_t i = 0; i < 64; ++i) {
        before[i] = rig.model.reg(static_cast<uint8_t>(0x06 + i));
      }
      const size_t n_log = rig.bus.log().size();
      bool sent = false;
      REQUIRE(rig.pca.flush_step(sent) == I2cStatus::OK);
      REQUIRE(sent);
      REQUIRE_EQ(rig.bus.log().size(), n_log + 1U);
      const Bytes& w = rig.bus.log().back().written;
      REQUIRE(w.size() >= 2U);
      CHECK_LE(w.size(), 1U + Pca9685::kMaxRun);
      const uint8_t first = static_cast<uint8_t>(w[0] - 0x06);
      const uint8_t last = static_cast<uint8_t>(first + w.size() - 2U);
      CHECK_NE(before[first], w[1]);
      CHECK_NE(before[last], w.back());
    }
    CHECK(rig.synced());
    for (uint8_t ch = 0; ch < 16; ++ch) {
      CHECK_EQ(rig.model.duty(ch), want[ch]);
    }
  }
}

TEST_CASE("pca9685 model: auto-increment only with MODE1.AI, PRE_SCALE only asleep, ALL_LED, wrap") {
  Pca9685Model m;
  CHECK(m.asleep());
  CHECK_EQ(m.reg(0x00), 0x11);
  CHECK_EQ(m.reg(0xFE), 0x1E);
  CHECK_EQ(m.duty(0), 0);
  // AI clear: every byte to the same register.
  const uint8_t no_ai[4] = {0x06, 0x11, 0x22, 0x33};
  m.on_write(no_ai, 4, 0);
  CHECK_EQ(m.reg(0x06), 0x33);
  CHECK_EQ(m.reg(0x07), 0x00);
  // PRE_SCALE while asleep: taken.
  const uint8_t pre[2] = {0xFE, 0x79};
  m.on_write(pre, 2, 0);
  CHECK_EQ(m.reg(0xFE), 0x79);
  // Wake with AI; PRE_SCALE now ignored.
  const uint8_t wake[2] = {0x00, 0x20};
  m.on_write(wake, 2, 0);
  CHECK_FALSE(m.asleep());
  const uint8_t pre2[2] = {0xFE, 0x03};
  m.on_write(pre2, 2, 0);
  CHECK_EQ(m.reg(0xFE), 0x79);
  // AI set: sequential registers. LED0: ON = 0x100, OFF = 0x300 -> duty 0x200.
  const uint8_t led0[5] = {0x06, 0x00, 0x01, 0x00, 0x03};
  m.on_write(led0, 5, 0);
  CHECK_EQ(m.duty(0), 0x200);
  // Auto-increment past LED15_OFF_H (0x45) wraps to MODE1.
  const uint8_t wrap[3] = {0x45, 0x00, 0x20};
  m.on_write(wrap, 3, 0);
  CHECK_EQ(m.reg(0x45), 0x00);
  CHECK_EQ(m.reg(0x00), 0x20);
  CHECK_EQ(m.duty(15), 0x000);  // ON = OFF = 0: never high
  // ALL_LED: clear every channel's four registers, then ON_H full on: every channel on.
  const uint8_t all_off[5] = {0xFA, 0x00, 0x00, 0x00, 0x00};
  m.on_write(all_off, 5, 0);
  const uint8_t all_on[3] = {0xFB, 0x10, 0x00};
  m.on_write(all_on, 3, 0);
  for (uint8_t ch = 0; ch < 16; ++ch) {
    CHECK_EQ(m.duty(ch), 4096);
  }
  // Reads follow the pointer, with AI.
  const uint8_t ptr = 0x00;
  m.on_write(&ptr, 1, 0);
  uint8_t r[2] = {0, 0};
  m.on_read(r, 2, 0);
  CHECK_EQ(r[0], 0x20);
  CHECK_EQ(r[1], 0x04);
  CHECK_EQ(m.writes(), 9U);
}

TEST_CASE("pca9685 model: the Adafruit wing's TB6612 ports: PWM, IN2, IN1; drive sign; brake") {
  Pca9685Model m;
  const uint8_t wake[3] = {0x00, 0x20, 0x04};
  m.on_write(wake, 3, 0);
  auto set = [&](uint8_t ch, uint16_t duty) {
    uint8_t w[5] = {static_cast<uint8_t>(0x06 + 4 * ch), 0, 0, 0, 0};
    if (duty == 0) {
      w[4] = 0x10;
    } else if (duty >= 4096) {
      w[2] = 0x10;
    } else {
      w[3] = static_cast<uint8_t>(duty & 0xFF);
      w[4] = static_cast<uint8_t>(duty >> 8);
    }
    m.on_write(w, 5, 0);
  };
  const uint8_t pins[4][3] = {{8, 9, 10}, {13, 12, 11}, {2, 3, 4}, {7, 6, 5}};
  for (uint8_t p = 0; p < 4; ++p) {
    const uint8_t port = static_cast<uint8_t>(p + 1);
    set(pins[p][0], 1024);
    set(pins[p][2], 4096);  // IN1 high
    set(pins[p][1], 0);     // IN2 low
    CHECK_EQ(m.motor_drive(port), 0.25);
    CHECK_FALSE(m.motor_brake(port));
    set(pins[p][2], 0);
    set(pins[p][1], 4096);
    CHECK_EQ(m.motor_drive(port), -0.25);
    set(pins[p][2], 4096);
    CHECK_EQ(m.motor_drive(port), 0.0);
    CHECK(m.motor_brake(port));
    set(pins[p][2], 0);
    set(pins[p][1], 0);
    CHECK_EQ(m.motor_drive(port), 0.0);
    CHECK_FALSE(m.motor_brake(port));
  }
  CHECK_EQ(m.motor_drive(5), 0.0);
}
