// MotorBank (TB6612 channels on three PCA9685 wings) against the chip models, with the
// reference wiring (deltahand_feather/board_map.hpp).
#include <stdint.h>

#include <memory>
#include <vector>

#include "check.hpp"
#include "control/motor_output.hpp"
#include "deltahand_feather/board_map.hpp"
#include "drivers/motor_bank.hpp"
#include "models/pca9685_model.hpp"
#include "models/sim_i2c_bus.hpp"

using tilde::control::MotorCommand;
using tilde::drivers::kMotorBoards;
using tilde::drivers::kMotors;
using tilde::drivers::MotorBank;
using tilde::hal::I2cStatus;
using tilde::proto::Mode;
using tilde::sim::Pca9685Model;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;
namespace board = tilde::board;

namespace {

using Bytes = std::vector<uint8_t>;

MotorCommand command(Mode mode = Mode::POSITION, uint16_t enabled = 0x0FFF) {
  MotorCommand c{};
  c.enabled = enabled;
  c.mode = mode;
  return c;
}

struct Rig {
  SimClock clock;
  SimI2cBus bus{clock};
  Pca9685Model models[kMotorBoards];
  MotorBank bank{bus, board::kMotorAddr, board::kMotorMap};
  explicit Rig(bool begin = true) {
    for (uint8_t b = 0; b < kMotorBoards; ++b) {
      bus.attach(board::kMotorAddr[b], &models[b]);
    }
    bus.set_logging(true);
    if (begin) {
      CHECK_EQ(bank.begin(board::kPwmHz), 0);
      bus.clear_log();
    }
  }
  // Flushes until nothing is pending; returns the writes made (the health check's
  // MODE1 reads, one every MotorBank::kCheckSteps write() calls, are left out).
  int flush_all() {
    const size_t before = bus.log().size();
    int n = 0;
    while (bank.flush_step() && n < 1000) {
      ++n;
    }
    int writes = 0;
    for (size_t i = before; i < bus.log().size(); ++i) {
      writes += bus.log()[i].is_read ? 0 : 1;
    }
    return writes;
  }
  // The bus log without the health check's reads.
  std::vector<tilde::sim::I2cRecord> writes() const {
    std::vector<tilde::sim::I2cRecord> w;
    for (const auto& r : bus.log()) {
      if (!r.is_read) {
        w.push_back(r);
      }
    }
    return w;
  }
  // Transactions to `addr` in the log.
  int to(uint8_t addr) const {
    int n = 0;
    for (const auto& r : bus.log()) {
      n += r.addr == addr ? 1 : 0;
    }
    return n;
  }
  double drive(uint8_t joint) const {
    const auto& mp = board::kMotorMap[joint];
    return models[mp.board].motor_drive(mp.port);
  }
  bool brake(uint8_t joint) const {
    const auto& mp = board::kMotorMap[joint];
    return models[mp.board].motor_brake(mp.port);
  }
};

// What joint j should see on its bridge for effort e.
double expected_drive(int e) {
  const int m = e < 0 ? -e : e;
  const double d = static_cast<double>(m * 4096 / 1000) / 4096.0;
  return e < 0 ? -d : d;
}

}  // namespace

TEST_CASE("motor bank: begin() configures the three wings, every motor coasting") {
  Rig rig(false);
  CHECK_EQ(rig.bank.boards_down(), 0x7);  // down until begin()
  CHECK_EQ(rig.bank.begin(board::kPwmHz), 0);
  CHECK_EQ(rig.bus.log().size(), 3U * 9U);  // the sequence per wing: see test_pca9685
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    CHECK_EQ(rig.bus.log()[9U * b].addr, board::kMotorAddr[b]);
    CHECK_FALSE(rig.models[b].asleep());
    CHECK_EQ(rig.models[b].reg(0xFE), 3);
    CHECK(rig.bank.board_up(b));
    CHECK_EQ(rig.bank.losses(b), 0);
  }
  CHECK_EQ(rig.bank.boards_down(), 0);
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), 0.0);
    CHECK_FALSE(rig.brake(j));
  }
  CHECK_FALSE(rig.bank.flush_pending());
  CHECK_FALSE(rig.bank.flush_step());
}

TEST_CASE("motor bank: one motor's changes, byte for byte (joint 2 = wing 0x60, M1: PWM 8, IN2 9, IN1 10)") {
  Rig rig;
  MotorCommand c = command();
  c.effort[2] = 500;  // duty 2048 = 0x800: LED8_OFF_H 0x10 -> 0x08; IN1 (ch 10) low -> high
  rig.bank.write(c);
  CHECK(rig.bank.flush_pending());
  CHECK_EQ(rig.flush_all(), 2);
  REQUIRE_EQ(rig.writes().size(), 2U);
  CHECK_EQ(rig.writes()[0].addr, 0x60);
  CHECK(rig.writes()[0].written == Bytes({0x29, 0x08}));              // LED8_OFF_H
  CHECK(rig.writes()[1].written == Bytes({0x31, 0x00}));  // LED10_OFF_H: the level flips by one byte
  CHECK_EQ(rig.drive(2), 0.5);
  CHECK_EQ(rig.bank.duty(2), 2048);
  CHECK_EQ(rig.bank.direction(2), 1);
  for (uint8_t j = 0; j < kMotors; ++j) {
    if (j != 2) {
      CHECK_EQ(rig.drive(j), 0.0);
    }
  }

  // 500 -> 600: duty 2457 = 0x999: only LED8's OFF bytes.
  rig.bus.clear_log();
  c.effort[2] = 600;
  rig.bank.write(c);
  CHECK_EQ(rig.flush_all(), 1);
  REQUIRE_EQ(rig.writes().size(), 1U);
  CHECK(rig.writes()[0].written == Bytes({0x28, 0x99, 0x09}));
  CHECK_EQ(rig.drive(2), 2457.0 / 4096.0);

  // Reverse at 500: the PWM's OFF bytes, then IN2 up and IN1 down by their OFF_H bytes
  // alone, 3 bytes apart each (re-sending 3 costs more than a new write).
  rig.bus.clear_log();
  c.effort[2] = -500;
  rig.bank.write(c);
  CHECK_EQ(rig.flush_all(), 3);
  REQUIRE_EQ(rig.writes().size(), 3U);
  CHECK(rig.writes()[0].written == Bytes({0x28, 0x00, 0x08}));  // LED8_OFF_L/H: 2048
  CHECK(rig.writes()[1].written == Bytes({0x2D, 0x00}));        // LED9_OFF_H (IN2 high)
  CHECK(rig.writes()[2].written == Bytes({0x31, 0x10}));        // LED10_OFF_H (IN1 low)
  CHECK_EQ(rig.drive(2), -0.5);
  CHECK_EQ(rig.bank.direction(2), -1);

  // The same command again: nothing to write (this 4th write() brings a health check).
  rig.bus.clear_log();
  rig.bank.write(c);
  CHECK_EQ(rig.flush_all(), 0);
  CHECK(rig.writes().empty());
  REQUIRE_EQ(rig.bus.log().size(), 1U);
  CHECK(rig.bus.log()[0].is_read);
  CHECK_FALSE(rig.bank.flush_pending());
  CHECK_FALSE(rig.bank.flush_step());

  // Back to 0: coast (both inputs low, PWM full off).
  c.effort[2] = 0;
  rig.bank.write(c);
  rig.flush_all();
  CHECK_EQ(rig.drive(2), 0.0);
  CHECK_FALSE(rig.brake(2));
  CHECK_EQ(rig.models[0].duty(8), 0);
  CHECK_EQ(rig.models[0].duty(9), 0);
  CHECK_EQ(rig.models[0].duty(10), 0);
}

TEST_CASE("motor bank: duty = |effort| * 4096 / 1000 exactly for every effort, clamped to +-1000") {
  Rig rig;
  MotorCommand c = command();
  for (int e = -1000; e <= 1000; ++e) {
    c.effort[5] = static_cast<int16_t>(e);
    rig.bank.write(c);
    const int m = e < 0 ? -e : e;
    REQUIRE_EQ(rig.bank.duty(5), m * 4096 / 1000);
    REQUIRE_EQ(rig.bank.direction(5), e > 0 ? 1 : (e < 0 ? -1 : 0));
  }
  const int16_t big[] = {1001, 1500, 32767, -1001, -32768};
  for (int16_t e : big) {
    c.effort[5] = e;
    rig.bank.write(c);
    CHECK_EQ(rig.bank.duty(5), 4096);
    CHECK_EQ(rig.bank.direction(5), e > 0 ? 1 : -1);
  }
  // Full on reaches the bridge as 100 %.
  c.effort[5] = 1000;
  rig.bank.write(c);
  rig.flush_all();
  CHECK_EQ(rig.drive(5), 1.0);
  c.effort[5] = -1000;
  rig.bank.write(c);
  rig.flush_all();
  CHECK_EQ(rig.drive(5), -1.0);
}

TEST_CASE("motor bank: disabled joints, IDLE and ESTOP give effort 0 (coast)") {
  Rig rig;
  MotorCommand c = command(Mode::POSITION, 0x0F0F);
  for (uint8_t j = 0; j < kMotors; ++j) {
    c.effort[j] = static_cast<int16_t>(j % 2U == 0U ? 700 : -700);
  }
  rig.bank.write(c);
  rig.flush_all();
  for (uint8_t j = 0; j < kMotors; ++j) {
    const bool on = (0x0F0FU & (1U << j)) != 0U;
    CHECK_EQ(rig.drive(j), on ? expected_drive(c.effort[j]) : 0.0);
    CHECK_EQ(rig.bank.duty(j), on ? 2867 : 0);
    CHECK_FALSE(rig.brake(j));
  }
  const Mode stops[] = {Mode::IDLE, Mode::ESTOP};
  for (Mode mode : stops) {
    MotorCommand run = command(Mode::TWIN);
    for (uint8_t j = 0; j < kMotors; ++j) {
      run.effort[j] = 300;
    }
    rig.bank.write(run);
    rig.flush_all();
    CHECK_EQ(rig.drive(7), expected_drive(300));
    MotorCommand stop = run;
    stop.mode = mode;
    rig.bank.write(stop);
    rig.flush_all();
    for (uint8_t j = 0; j < kMotors; ++j) {
      CHECK_EQ(rig.drive(j), 0.0);
      CHECK_FALSE(rig.brake(j));
      CHECK_EQ(rig.bank.duty(j), 0);
      CHECK_EQ(rig.bank.direction(j), 0);
    }
  }
}

TEST_CASE("motor bank: flushes go round robin over the boards with changes") {
  Rig rig;
  MotorCommand c = command();
  c.effort[8] = 500;  // wing 0x60, M3: PWM 2 (byte 11), IN1 4 (bytes 17..19)
  c.effort[2] = 500;  // wing 0x60, M1: PWM 8 (byte 35), IN1 10 (bytes 41..43)
  c.effort[4] = 500;  // wing 0x61, M1: 2 runs
  c.effort[0] = 500;  // wing 0x62, M1: 2 runs
  rig.bank.write(c);
  CHECK_EQ(rig.flush_all(), 8);
  const uint8_t order[8] = {0x60, 0x61, 0x62, 0x60, 0x61, 0x62, 0x60, 0x60};
  REQUIRE_EQ(rig.writes().size(), 8U);
  for (size_t i = 0; i < 8; ++i) {
    CHECK_EQ(rig.writes()[i].addr, order[i]);
  }
  // Board 0's runs, lowest first.
  CHECK(rig.writes()[0].written == Bytes({0x11, 0x08}));
  CHECK(rig.writes()[3].written == Bytes({0x19, 0x00}));  // LED4_OFF_H
  CHECK(rig.writes()[6].written == Bytes({0x29, 0x08}));
  CHECK(rig.writes()[7].written == Bytes({0x31, 0x00}));  // LED10_OFF_H
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), expected_drive(c.effort[j]));
  }
}

TEST_CASE("motor bank: every motor changing: all 12 bridges driven as commanded") {
  Rig rig;
  MotorCommand c = command();
  for (int round = 0; round < 6; ++round) {
    for (uint8_t j = 0; j < kMotors; ++j) {
      const int mag = 150 + 60 * j + 20 * round;  // up to 910
      c.effort[j] = static_cast<int16_t>(((j + round) % 2 == 0) ? mag : -mag);
    }
    rig.bank.write(c);
    // Every motor reverses: per wing 4 PWM channels (OFF_L/OFF_H) and 8 inputs (OFF_H),
    // each 3 bytes from the next: at most 12 short writes per wing.
    const int n = rig.flush_all();
    CHECK_GE(n, 6);
    CHECK_LE(n, 36);
    for (uint8_t j = 0; j < kMotors; ++j) {
      CHECK_EQ(rig.drive(j), expected_drive(c.effort[j]));
      CHECK_FALSE(rig.brake(j));
    }
  }
}

TEST_CASE("motor bank: the health check reads one wing's MODE1 every kCheckSteps writes, wings in turn") {
  Rig rig;
  const MotorCommand idle = command(Mode::IDLE);
  std::vector<uint8_t> order;
  for (int k = 1; k <= 6 * MotorBank::kCheckSteps; ++k) {
    rig.bus.clear_log();
    rig.bank.write(idle);
    rig.flush_all();
    CHECK_EQ(rig.bus.log().size(), k % MotorBank::kCheckSteps == 0 ? 1U : 0U);
    for (const auto& r : rig.bus.log()) {
      CHECK(r.is_read);
      CHECK(r.written == Bytes({0x00}));  // MODE1
      CHECK(r.read == Bytes({0x20}));
      order.push_back(r.addr);
    }
  }
  CHECK(order == Bytes({0x60, 0x61, 0x62, 0x60, 0x61, 0x62}));
  CHECK_EQ(rig.bank.boards_down(), 0);
}

TEST_CASE("motor bank: a wing power-cycled while driving: told by MODE1, every motor off, set up again, driven") {
  Rig rig;
  MotorCommand c = command();
  for (uint8_t j = 0; j < kMotors; ++j) {
    c.effort[j] = static_cast<int16_t>(j % 2U == 0U ? 400 : -400);
  }
  rig.bank.write(c);
  rig.flush_all();
  for (uint8_t j = 0; j < kMotors; ++j) {
    REQUIRE_EQ(rig.drive(j), expected_drive(c.effort[j]));
  }
  // Wing 0x61 off and on between two transactions: no NACK, it is back in its
  // power-on state (asleep: its motors stop; auto-increment off).
  rig.models[1].set_powered(false);
  rig.models[1].set_powered(true);
  int writes = 0;
  while (rig.bank.boards_down() == 0 && writes < 3 * MotorBank::kCheckSteps) {
    c.effort[4] = static_cast<int16_t>(c.effort[4] + 10);  // joint 4 is on 0x61: writes go there
    rig.bank.write(c);
    rig.flush_all();
    ++writes;
  }
  // Found by the check within one round of the three wings.
  CHECK_LE(writes, 3 * MotorBank::kCheckSteps);
  CHECK_EQ(rig.bank.boards_down(), 0x2);
  CHECK_EQ(rig.bank.losses(1), 1);
  CHECK_EQ(rig.bank.board_fault(1), 0x61 + 256 * 0x11);  // MODE1 read 0x11, the bus fine
  // Down: every motor of the hand off (the other wings too), whatever is commanded;
  // the wing is set up again, one transaction per write().
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), 0.0);
  }
  int steps = 0;
  while (rig.bank.boards_down() != 0 && steps < 20) {
    rig.bus.clear_log();
    c.effort[4] = static_cast<int16_t>(c.effort[4] + 10);
    rig.bank.write(c);
    rig.flush_all();
    ++steps;
    CHECK_EQ(rig.to(0x61), 1);
    for (uint8_t j = 0; j < kMotors; ++j) {
      CHECK_EQ(rig.drive(j), 0.0);
      CHECK_EQ(rig.bank.duty(j), 0);
    }
  }
  CHECK_EQ(steps, 9);  // the whole sequence (test_pca9685), verified by MODE1
  CHECK_EQ(rig.models[1].reg(0x00), 0x20);
  CHECK_EQ(rig.models[1].reg(0xFE), 3);
  CHECK_EQ(rig.models[1].reg(0x01), 0x04);
  CHECK_EQ(rig.bank.losses(1), 1);
  // Up: driven again as commanded, on every wing.
  rig.bank.write(c);
  rig.flush_all();
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), expected_drive(c.effort[j]));
  }
}

TEST_CASE("motor bank: a wing with its supply off: lost at the first NACK, one retry per kRetrySteps, back when on") {
  Rig rig;
  MotorCommand c = command();
  for (uint8_t j = 0; j < kMotors; ++j) {
    c.effort[j] = 400;
  }
  rig.bank.write(c);
  rig.flush_all();
  rig.models[2].set_powered(false);
  c.effort[0] = 500;  // joint 0 is on 0x62
  rig.bank.write(c);
  rig.bus.clear_log();
  rig.flush_all();
  CHECK_EQ(rig.bank.boards_down(), 0x4);
  CHECK_EQ(rig.bank.board_fault(2), 0x62 + 65536 * 1);  // NACK_ADDR
  // All off at once: one ALL_LED_OFF_H write to each wing still up.
  CHECK_EQ(rig.drive(4), 0.0);
  CHECK_EQ(rig.drive(2), 0.0);
  int cuts = 0;
  for (const auto& r : rig.bus.log()) {
    cuts += r.written == Bytes({0xFD, 0x10}) ? 1 : 0;
  }
  CHECK_EQ(cuts, 2);
  // Off for 4 * kRetrySteps writes: the setup tried at once, then every kRetrySteps,
  // one NACK each (no NACK storm); nothing driven.
  rig.bus.clear_log();
  for (int k = 0; k < 4 * MotorBank::kRetrySteps; ++k) {
    rig.bank.write(c);
    rig.flush_all();
    for (uint8_t j = 0; j < kMotors; ++j) {
      REQUIRE_EQ(rig.drive(j), 0.0);
    }
  }
  CHECK_EQ(rig.to(0x62), 1 + 3);
  CHECK_EQ(rig.bank.losses(2), 1);  // one loss, however many retries
  CHECK_EQ(rig.bank.board_fault(2), 0x62 + 65536 * 1);
  // On again: set up at the next retry, then driven.
  rig.models[2].set_powered(true);
  int k = 0;
  while (rig.bank.boards_down() != 0 && k < 2 * MotorBank::kRetrySteps) {
    rig.bank.write(c);
    rig.flush_all();
    ++k;
  }
  CHECK_EQ(rig.bank.boards_down(), 0);
  CHECK_LE(k, MotorBank::kRetrySteps + 9);
  CHECK_EQ(rig.models[2].reg(0xFE), 3);
  rig.bank.write(c);
  rig.flush_all();
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), expected_drive(c.effort[j]));
  }
}

TEST_CASE("motor bank: begin() with a wing missing: the others set up, the missing one down and retried") {
  Rig rig(false);
  rig.bus.set_present(0x62, false);
  CHECK_EQ(rig.bank.begin(board::kPwmHz), 0x4);
  CHECK_FALSE(rig.models[0].asleep());
  CHECK_FALSE(rig.models[1].asleep());
  CHECK(rig.models[2].asleep());
  CHECK_EQ(rig.bank.boards_down(), 0x4);
  CHECK_EQ(rig.bank.losses(2), 1);
  CHECK_EQ(rig.bank.board_fault(2), 0x62 + 65536 * 1);
  rig.bus.set_present(0x62, true);
  MotorCommand c = command();
  c.effort[0] = 300;
  int k = 0;
  while (rig.bank.boards_down() != 0 && k < 2 * MotorBank::kRetrySteps) {
    rig.bank.write(c);
    rig.flush_all();
    CHECK_EQ(rig.drive(0), 0.0);
    ++k;
  }
  CHECK_EQ(k, MotorBank::kRetrySteps + 8);  // the retry waits kRetrySteps, then 9 steps
  CHECK_FALSE(rig.models[2].asleep());
  rig.bank.write(c);
  rig.flush_all();
  CHECK_EQ(rig.drive(0), expected_drive(300));
  CHECK_EQ(rig.bank.begin(board::kPwmHz), 0);
}
