#include "drivers/motor_bank.hpp"

namespace tilde {
namespace drivers {
namespace {

struct PortPins {
  uint8_t pwm;
  uint8_t in2;
  uint8_t in1;
};

// Adafruit DC Motor FeatherWing: PCA9685 channels per motor port (1..4).
PortPins pins(uint8_t port) {
  switch (port) {
    case 1:
      return PortPins{8, 9, 10};
    case 2:
      return PortPins{13, 12, 11};
    case 3:
      return PortPins{2, 3, 4};
    default:
      return PortPins{7, 6, 5};
  }
}

// |effort| (0..1000 permille) to a PCA9685 duty (0..4096): floor(m * 4096 / 1000) by
// multiply and shift. 268436 / 65536 = 4.0960083: exact floor for every m in 0..1000
// (1000 -> 4096, full on); the product stays below 2^29.
uint16_t duty_for(uint16_t m) { return static_cast<uint16_t>((static_cast<uint32_t>(m) * 268436UL) >> 16); }

}  // namespace

MotorBank::MotorBank(hal::I2cBus& bus, const uint8_t (&addr)[kMotorBoards], const MotorPort (&map)[kMotors])
    : boards_{Pca9685(bus, addr[0]), Pca9685(bus, addr[1]), Pca9685(bus, addr[2])}, map_{}, state_{} {
  for (uint8_t j = 0; j < kMotors; ++j) {
    map_[j] = map[j];
    // The direction inputs are levels (a reversal then costs their OFF_H bytes only).
    if (map[j].board < kMotorBoards && map[j].port >= 1U && map[j].port <= 4U) {
      const PortPins p = pins(map[j].port);
      boards_[map[j].board].set_level(p.in1, false);
      boards_[map[j].board].set_level(p.in2, false);
    }
  }
  for (BoardState& s : state_) {
    s.phase = Phase::WAIT;  // down, and no retry before begin()
    s.wait = 0;
    s.fault_status = hal::I2cStatus::OK;
  }
}

uint8_t MotorBank::begin(uint16_t pwm_hz) {
  pwm_hz_ = pwm_hz;
  uint8_t down = 0;
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    BoardState& s = state_[b];
    s = BoardState{};
    s.phase = Phase::UP;
    s.fault_status = hal::I2cStatus::OK;
    if (!boards_[b].begin(pwm_hz)) {
      // Down from the start: reported like a loss, retried from the first writes.
      ++s.losses;
      s.fault_status = boards_[b].setup_error();
      s.fault_mode1 = s.fault_status == hal::I2cStatus::OK ? boards_[b].mode1() : 0U;
      failed_setup(b);
      down = static_cast<uint8_t>(down | (1U << b));
    }
  }
  // The setup left every output full off (a board that failed keeps that in its
  // shadow): every motor coasts.
  for (uint8_t j = 0; j < kMotors; ++j) {
    duty_[j] = 0;
    dir_[j] = 0;
  }
  next_board_ = 0;
  next_check_ = 0;
  check_count_ = 0;
  was_cut_ = true;
  return down;
}

void MotorBank::failed_setup(uint8_t b) {
  BoardState& s = state_[b];
  s.phase = Phase::WAIT;
  s.wait = kRetrySteps;
  s.step_due = false;
}

void MotorBank::lose(uint8_t b, hal::I2cStatus st, uint8_t mode1) {
  BoardState& s = state_[b];
  if (s.phase == Phase::UP) {
    if (s.losses < 0xFFFFU) {
      ++s.losses;
    }
    s.fault_status = st;
    s.fault_mode1 = mode1;
  }
  // Set up again from the next write() on.
  s.phase = Phase::SETUP;
  s.step_due = false;
  s.check_due = false;
  boards_[b].start_setup(pwm_hz_);
  // Every motor off now: an all-off write to each board that is up, coasting shadows.
  for (uint8_t c = 0; c < kMotorBoards; ++c) {
    state_[c].cut = state_[c].phase == Phase::UP;
  }
  for (uint8_t j = 0; j < kMotors; ++j) {
    apply(j, 0);
  }
  was_cut_ = true;
}

uint8_t MotorBank::boards_down() const {
  uint8_t m = 0;
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    if (state_[b].phase != Phase::UP) {
      m = static_cast<uint8_t>(m | (1U << b));
    }
  }
  return m;
}

int32_t MotorBank::board_fault(uint8_t board) const {
  if (board >= kMotorBoards) {
    return 0;
  }
  const BoardState& s = state_[board];
  return static_cast<int32_t>(boards_[board].addr()) + 256 * static_cast<int32_t>(s.fault_mode1) +
         65536 * static_cast<int32_t>(s.fault_status);
}

void MotorBank::write(const control::MotorCommand& cmd) {
  // Pacing: one setup transaction per write for a board being set up, a new setup
  // kRetrySteps writes after a failed one, a health check every kCheckSteps writes.
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    BoardState& s = state_[b];
    if (s.phase == Phase::WAIT && s.wait > 0U && --s.wait == 0U) {
      s.phase = Phase::SETUP;
      boards_[b].start_setup(pwm_hz_);
    }
    s.step_due = s.phase == Phase::SETUP;
  }
  bool waiting = false;
  for (const BoardState& s : state_) {
    waiting = waiting || s.check_due;
  }
  if (waiting && check_waited_ < 0xFFU) {
    ++check_waited_;
  }
  if (++check_count_ >= kCheckSteps) {
    check_count_ = 0;
    for (uint8_t k = 0; k < kMotorBoards; ++k) {
      const uint8_t b = next_check_;
      next_check_ = static_cast<uint8_t>(b + 1U == kMotorBoards ? 0U : b + 1U);
      if (state_[b].phase == Phase::UP) {
        state_[b].check_due = true;
        break;
      }
    }
  }
  // Motors run in POSITION and TWIN with every board up; otherwise all coast.
  const bool run = cmd.mode != proto::Mode::IDLE && cmd.mode != proto::Mode::ESTOP && boards_down() == 0U;
  // Entering IDLE or ESTOP: every output off first, one short write per board, before
  // the per-channel registers follow.
  if (!run && !was_cut_) {
    for (BoardState& s : state_) {
      s.cut = s.phase == Phase::UP;
    }
  }
  was_cut_ = !run;
  for (uint8_t j = 0; j < kMotors; ++j) {
    int16_t e = cmd.effort[j];
    if (!run || (cmd.enabled & (1U << j)) == 0U) {
      e = 0;
    }
    apply(j, e);
  }
}

void MotorBank::apply(uint8_t j, int16_t e) {
  if (e > 1000) {
    e = 1000;
  } else if (e < -1000) {
    e = -1000;
  }
  const uint16_t mag = static_cast<uint16_t>(e < 0 ? -e : e);
  const int8_t dir = static_cast<int8_t>(e > 0 ? 1 : (e < 0 ? -1 : 0));
  const uint16_t duty = duty_for(mag);
  duty_[j] = duty;
  dir_[j] = dir;

  const MotorPort& mp = map_[j];
  if (mp.board >= kMotorBoards || mp.port < 1U || mp.port > 4U) {
    return;  // not wired: nothing to drive
  }
  Pca9685& b = boards_[mp.board];
  const PortPins p = pins(mp.port);
  // Effort > 0: IN1 high, IN2 low; < 0 the reverse; 0: both low (coast), duty 0.
  b.set_level(p.in1, dir > 0);
  b.set_level(p.in2, dir < 0);
  b.set_duty(p.pwm, duty);
}

bool MotorBank::flush_step() {
  // 1. All-off writes: safety first.
  for (uint8_t c = 0; c < kMotorBoards; ++c) {
    BoardState& s = state_[c];
    if (s.cut) {
      s.cut = false;
      if (s.phase != Phase::UP) {
        continue;  // its setup begins with all off
      }
      const hal::I2cStatus st = boards_[c].all_off();
      if (st != hal::I2cStatus::OK) {
        lose(c, st, 0);
      }
      return true;
    }
  }
  // 2. This write's setup transaction of a board being set up.
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    BoardState& s = state_[b];
    if (s.step_due) {
      s.step_due = false;
      const Pca9685::Setup r = boards_[b].setup_step();
      if (r == Pca9685::Setup::DONE) {
        s.phase = Phase::UP;
      } else if (r == Pca9685::Setup::FAILED) {
        failed_setup(b);
      }
      return true;
    }
  }
  // 3. The health check: a NACK, or MODE1 not as the setup left it, loses the board.
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    BoardState& s = state_[b];
    if (s.check_due && check_allowed()) {
      s.check_due = false;
      check_waited_ = 0;
      const hal::I2cStatus st = boards_[b].read_mode1();
      if (st != hal::I2cStatus::OK) {
        lose(b, st, 0);
      } else if (!Pca9685::set_up(boards_[b].mode1())) {
        lose(b, st, boards_[b].mode1());
      }
      return true;
    }
  }
  // 4. Changed LED registers, boards that are up in turn.
  uint8_t b = next_board_;
  for (uint8_t k = 0; k < kMotorBoards; ++k) {
    if (state_[b].phase == Phase::UP && boards_[b].dirty()) {
      bool sent = false;
      const hal::I2cStatus st = boards_[b].flush_step(sent);
      next_board_ = static_cast<uint8_t>(b + 1U == kMotorBoards ? 0U : b + 1U);
      if (st != hal::I2cStatus::OK) {
        lose(b, st, 0);  // what the chip holds is unknown: set it up again
      }
      return true;
    }
    b = static_cast<uint8_t>(b + 1U == kMotorBoards ? 0U : b + 1U);
  }
  return false;
}

bool MotorBank::flush_pending() const {
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    const BoardState& s = state_[b];
    if ((s.cut && s.phase == Phase::UP) || s.step_due || (s.check_due && check_allowed()) ||
        (s.phase == Phase::UP && boards_[b].dirty())) {
      return true;
    }
  }
  return false;
}

}  // namespace drivers
}  // namespace tilde
