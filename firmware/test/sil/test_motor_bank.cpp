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
      CHECK(bank.begin(board::kPwmHz) == I2cStatus::OK);
      bus.clear_log();
    }
  }
  int flush_all() {
    int n = 0;
    while (bank.flush_step() && n < 1000) {
      ++n;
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
  CHECK(rig.bank.begin(board::kPwmHz) == I2cStatus::OK);
  CHECK_EQ(rig.bus.log().size(), 3U * 7U);
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    CHECK_EQ(rig.bus.log()[7U * b].addr, board::kMotorAddr[b]);
    CHECK_FALSE(rig.models[b].asleep());
    CHECK_EQ(rig.models[b].reg(0xFE), 3);
    CHECK_EQ(rig.bank.board_failures(b), 0);
  }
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
  REQUIRE_EQ(rig.bus.log().size(), 2U);
  CHECK_EQ(rig.bus.log()[0].addr, 0x60);
  CHECK(rig.bus.log()[0].written == Bytes({0x29, 0x08}));              // LED8_OFF_H
  CHECK(rig.bus.log()[1].written == Bytes({0x31, 0x00}));  // LED10_OFF_H: the level flips by one byte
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
  REQUIRE_EQ(rig.bus.log().size(), 1U);
  CHECK(rig.bus.log()[0].written == Bytes({0x28, 0x99, 0x09}));
  CHECK_EQ(rig.drive(2), 2457.0 / 4096.0);

  // Reverse at 500: the PWM's OFF bytes, then IN2 up and IN1 down by their OFF_H bytes
  // alone, 3 bytes apart each (re-sending 3 costs more than a new write).
  rig.bus.clear_log();
  c.effort[2] = -500;
  rig.bank.write(c);
  CHECK_EQ(rig.flush_all(), 3);
  REQUIRE_EQ(rig.bus.log().size(), 3U);
  CHECK(rig.bus.log()[0].written == Bytes({0x28, 0x00, 0x08}));  // LED8_OFF_L/H: 2048
  CHECK(rig.bus.log()[1].written == Bytes({0x2D, 0x00}));        // LED9_OFF_H (IN2 high)
  CHECK(rig.bus.log()[2].written == Bytes({0x31, 0x10}));        // LED10_OFF_H (IN1 low)
  CHECK_EQ(rig.drive(2), -0.5);
  CHECK_EQ(rig.bank.direction(2), -1);

  // The same command again: nothing to send.
  rig.bus.clear_log();
  rig.bank.write(c);
  CHECK_FALSE(rig.bank.flush_pending());
  CHECK_FALSE(rig.bank.flush_step());
  CHECK(rig.bus.log().empty());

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
  REQUIRE_EQ(rig.bus.log().size(), 8U);
  for (size_t i = 0; i < 8; ++i) {
    CHECK_EQ(rig.bus.log()[i].addr, order[i]);
  }
  // Board 0's runs, lowest first.
  CHECK(rig.bus.log()[0].written == Bytes({0x11, 0x08}));
  CHECK(rig.bus.log()[3].written == Bytes({0x19, 0x00}));  // LED4_OFF_H
  CHECK(rig.bus.log()[6].written == Bytes({0x29, 0x08}));
  CHECK(rig.bus.log()[7].written == Bytes({0x31, 0x00}));  // LED10_OFF_H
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

TEST_CASE("motor bank: a board that fails: counted, one retry per write(), others served, resync") {
  Rig rig;
  MotorCommand c = command();
  for (uint8_t j = 0; j < kMotors; ++j) {
    c.effort[j] = 400;
  }
  rig.bus.set_present(0x61, false);
  for (uint8_t n = 1; n <= 4; ++n) {
    rig.bus.clear_log();
    c.effort[0] = static_cast<int16_t>(400 + n);  // something new on the good boards too
    c.effort[2] = static_cast<int16_t>(400 + n);
    rig.bank.write(c);
    rig.flush_all();
    CHECK_EQ(rig.bank.board_failures(0), 0);
    CHECK_EQ(rig.bank.board_failures(1), n);
    CHECK_EQ(rig.bank.board_failures(2), 0);
    CHECK(rig.bank.last_error(1) == I2cStatus::NACK_ADDR);
    int to_dead = 0;
    for (const auto& r : rig.bus.log()) {
      to_dead += r.addr == 0x61 ? 1 : 0;
    }
    CHECK_EQ(to_dead, 1);                      // one try per control step, no NACK storm
    CHECK_FALSE(rig.bank.flush_pending());     // the dead board waits for the next write()
    CHECK_EQ(rig.drive(0), expected_drive(400 + n));
    CHECK_EQ(rig.drive(2), expected_drive(400 + n));
    // Joints 4..7 are on wing 0x61: reported once the failures reach kFailLimit.
    CHECK_EQ(rig.bank.failed_joints(), n >= MotorBank::kFailLimit ? 0x00F0 : 0);
  }
  rig.bus.set_present(0x61, true);
  rig.bus.clear_log();
  rig.bank.write(c);
  rig.flush_all();
  CHECK_EQ(rig.bank.board_failures(1), 0);
  CHECK_EQ(rig.bank.failed_joints(), 0);
  // The whole LED block is rewritten (the chip's state was unknown): 30 + 30 + 4 bytes.
  std::vector<size_t> sizes;
  for (const auto& r : rig.bus.log()) {
    if (r.addr == 0x61) {
      sizes.push_back(r.written.size());
    }
  }
  CHECK(sizes == std::vector<size_t>({31, 31, 5}));
  for (uint8_t j = 0; j < kMotors; ++j) {
    CHECK_EQ(rig.drive(j), expected_drive(c.effort[j]));
  }
}

TEST_CASE("motor bank: begin() with a wing missing returns its error and sets up the others") {
  Rig rig(false);
  rig.bus.set_present(0x62, false);
  CHECK(rig.bank.begin(board::kPwmHz) == I2cStatus::NACK_ADDR);
  CHECK_FALSE(rig.models[0].asleep());
  CHECK_FALSE(rig.models[1].asleep());
  CHECK(rig.models[2].asleep());
  CHECK_EQ(rig.bank.board_failures(2), 1);
  CHECK(rig.bank.last_error(2) == I2cStatus::NACK_ADDR);
  rig.bus.set_present(0x62, true);
  CHECK(rig.bank.begin(board::kPwmHz) == I2cStatus::OK);
  CHECK_EQ(rig.bank.board_failures(2), 0);
  CHECK_FALSE(rig.models[2].asleep());
}
