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
    : boards_{Pca9685(bus, addr[0]), Pca9685(bus, addr[1]), Pca9685(bus, addr[2])}, map_{} {
  for (uint8_t j = 0; j < kMotors; ++j) {
    map_[j] = map[j];
  }
}

hal::I2cStatus MotorBank::begin(uint16_t pwm_hz) {
  hal::I2cStatus first = hal::I2cStatus::OK;
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    // The direction inputs are levels (a reversal then costs their OFF_H bytes only);
    // begin() sends them low in that encoding.
    for (uint8_t j = 0; j < kMotors; ++j) {
      if (map_[j].board == b && map_[j].port >= 1U && map_[j].port <= 4U) {
        const PortPins p = pins(map_[j].port);
        boards_[b].set_level(p.in1, false);
        boards_[b].set_level(p.in2, false);
      }
    }
    const hal::I2cStatus st = boards_[b].begin(pwm_hz);
    if (st != hal::I2cStatus::OK) {
      last_error_[b] = st;
      if (failures_[b] < 0xFFU) {
        ++failures_[b];
      }
      if (first == hal::I2cStatus::OK) {
        first = st;
      }
    } else {
      failures_[b] = 0;
    }
  }
  // begin() left every output full off (a board that failed keeps that in its shadow
  // and resends it all on the next flushes): every motor coasts.
  for (uint8_t j = 0; j < kMotors; ++j) {
    duty_[j] = 0;
    dir_[j] = 0;
  }
  next_board_ = 0;
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    held_[b] = false;
  }
  return first;
}

void MotorBank::write(const control::MotorCommand& cmd) {
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    held_[b] = false;  // a board that failed gets its retry
  }
  const bool run = cmd.mode != proto::Mode::IDLE && cmd.mode != proto::Mode::ESTOP;
  // Entering IDLE or ESTOP: every output off first, one short write per board, before
  // the per-channel registers follow.
  if (!run && !was_cut_) {
    for (bool& c : cut_) {
      c = true;
    }
  }
  was_cut_ = !run;
  for (uint8_t j = 0; j < kMotors; ++j) {
    int16_t e = cmd.effort[j];
    if (!run || (cmd.enabled & (1U << j)) == 0U) {
      e = 0;
    }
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
      continue;  // not wired: nothing to drive
    }
    Pca9685& b = boards_[mp.board];
    const PortPins p = pins(mp.port);
    // Effort > 0: IN1 high, IN2 low; < 0 the reverse; 0: both low (coast), duty 0.
    b.set_level(p.in1, dir > 0);
    b.set_level(p.in2, dir < 0);
    b.set_duty(p.pwm, duty);
  }
}

bool MotorBank::flush_step() {
  for (uint8_t c = 0; c < kMotorBoards; ++c) {
    if (cut_[c]) {
      cut_[c] = false;
      const hal::I2cStatus st = boards_[c].all_off();
      if (st != hal::I2cStatus::OK) {
        last_error_[c] = st;
        boards_[c].invalidate();
      }
      return true;
    }
  }
  uint8_t b = next_board_;
  for (uint8_t k = 0; k < kMotorBoards; ++k) {
    if (!held_[b] && boards_[b].dirty()) {
      bool sent = false;
      const hal::I2cStatus st = boards_[b].flush_step(sent);
      next_board_ = static_cast<uint8_t>(b + 1U == kMotorBoards ? 0U : b + 1U);
      if (st != hal::I2cStatus::OK) {
        last_error_[b] = st;
        if (failures_[b] < 0xFFU) {
          ++failures_[b];
        }
        boards_[b].invalidate();  // what the chip holds is uncertain: resend everything
        held_[b] = true;          // ... from the next write() on
      } else {
        failures_[b] = 0;
      }
      return true;
    }
    b = static_cast<uint8_t>(b + 1U == kMotorBoards ? 0U : b + 1U);
  }
  return false;
}

bool MotorBank::flush_pending() const {
  for (uint8_t b = 0; b < kMotorBoards; ++b) {
    if (cut_[b]) {
      return true;
    }
    if (!held_[b] && boards_[b].dirty()) {
      return true;
    }
  }
  return false;
}

uint16_t MotorBank::failed_joints() const {
  uint16_t m = 0;
  for (uint8_t j = 0; j < kMotors; ++j) {
    const uint8_t b = map_[j].board;
    if (b < kMotorBoards && failures_[b] >= kFailLimit) {
      m = static_cast<uint16_t>(m | (1U << j));
    }
  }
  return m;
}

}  // namespace drivers
}  // namespace tilde
