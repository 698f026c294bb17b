#include "models/pca9685_model.hpp"

#include <string.h>

// Registers per the NXP datasheet (rev. 4): MODE1 0x00, MODE2 0x01, SUBADR1..3 0x02..0x04,
// ALLCALLADR 0x05, LEDn_ON_L/ON_H/OFF_L/OFF_H at 0x06 + 4n, ALL_LED_ON_L..OFF_H
// 0xFA..0xFD, PRE_SCALE 0xFE, TestMode 0xFF; 0x46..0xF9 reserved (writes ignored,
// reads 0).
//
// Auto-increment (MODE1.AI, as it stands at each byte): the pointer moves on after each
// byte, from 0x45 back to 0x00 and from 0xFF back to 0x00; with AI clear every byte of a
// write goes to the pointed register. PRE_SCALE is written only while SLEEP is set.
// Writing an ALL_LED register writes that byte of all 16 channels (ALL_LED reads 0).
// MODE1.RESTART is not modelled (reads 0). Outputs change at once (MODE2.OCH ignored).

namespace tilde {
namespace sim {
namespace {

constexpr uint8_t kMode1 = 0x00;
constexpr uint8_t kMode2 = 0x01;
constexpr uint8_t kLed0 = 0x06;
constexpr uint8_t kLastLed = 0x45;
constexpr uint8_t kAllLed = 0xFA;
constexpr uint8_t kPrescale = 0xFE;
constexpr uint8_t kSleep = 0x10;
constexpr uint8_t kAi = 0x20;
constexpr uint8_t kInvrt = 0x10;  // MODE2
constexpr uint8_t kFull = 0x10;   // bit 4 of ON_H / OFF_H

struct Pins {
  uint8_t pwm, in2, in1;
};

bool port_pins(uint8_t port, Pins& p) {
  switch (port) {
    case 1: p = Pins{8, 9, 10}; return true;
    case 2: p = Pins{13, 12, 11}; return true;
    case 3: p = Pins{2, 3, 4}; return true;
    case 4: p = Pins{7, 6, 5}; return true;
    default: return false;
  }
}

bool reserved(uint8_t r) { return r > kLastLed && r < kAllLed; }

uint8_t next_pointer(uint8_t r) { return (r == kLastLed || r == 0xFF) ? 0 : static_cast<uint8_t>(r + 1); }

}  // namespace

Pca9685Model::Pca9685Model() { power_on_reset(); }

void Pca9685Model::set_powered(bool on) {
  if (on && !powered_) {
    power_on_reset();
  }
  powered_ = on;
}

void Pca9685Model::power_on_reset() {
  memset(regs_, 0, sizeof regs_);
  pointer_ = 0;
  regs_[kMode1] = 0x11;  // SLEEP | ALLCALL
  regs_[kMode2] = 0x04;  // OUTDRV
  regs_[0x02] = 0xE2;    // SUBADR1..3, ALLCALLADR
  regs_[0x03] = 0xE4;
  regs_[0x04] = 0xE8;
  regs_[0x05] = 0xE0;
  for (int ch = 0; ch < 16; ++ch) {
    regs_[kLed0 + 4 * ch + 3] = kFull;  // LEDn_OFF_H: full off
  }
  regs_[kAllLed + 3] = kFull;
  regs_[kPrescale] = 0x1E;  // 200 Hz
}

bool Pca9685Model::on_write(const uint8_t* data, size_t n, uint64_t t_ns) {
  (void)t_ns;
  if (n == 0) {
    return true;
  }
  ++writes_;
  pointer_ = data[0];
  for (size_t i = 1; i < n; ++i) {
    const uint8_t r = pointer_;
    const uint8_t v = data[i];
    if (r == kPrescale) {
      if ((regs_[kMode1] & kSleep) != 0U) {
        regs_[r] = v;
      }
    } else if (r == kMode1) {
      regs_[r] = static_cast<uint8_t>(v & 0x7FU);  // RESTART not modelled
    } else if (r >= kAllLed && r <= kAllLed + 3) {
      for (int ch = 0; ch < 16; ++ch) {
        regs_[kLed0 + 4 * ch + (r - kAllLed)] = v;
      }
      regs_[r] = v;
    } else if (!reserved(r)) {
      regs_[r] = v;
    }
    if ((regs_[kMode1] & kAi) != 0U) {
      pointer_ = next_pointer(pointer_);
    }
  }
  return true;
}

void Pca9685Model::on_read(uint8_t* data, size_t n, uint64_t t_ns) {
  (void)t_ns;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t r = pointer_;
    data[i] = (reserved(r) || (r >= kAllLed && r <= kAllLed + 3)) ? 0 : regs_[r];
    if ((regs_[kMode1] & kAi) != 0U) {
      pointer_ = next_pointer(pointer_);
    }
  }
}

bool Pca9685Model::asleep() const { return (regs_[kMode1] & kSleep) != 0U; }

uint16_t Pca9685Model::duty(uint8_t channel) const {
  if (channel >= 16 || asleep() || !powered_) {
    return 0;
  }
  const uint8_t* r = &regs_[kLed0 + 4 * channel];
  uint16_t d;
  if ((r[3] & kFull) != 0U) {
    d = 0;  // full off wins over full on
  } else if ((r[1] & kFull) != 0U) {
    d = 4096;
  } else {
    const uint16_t on = static_cast<uint16_t>(((r[1] & 0x0FU) << 8) | r[0]);
    const uint16_t off = static_cast<uint16_t>(((r[3] & 0x0FU) << 8) | r[2]);
    d = static_cast<uint16_t>((off - on) & 0x0FFF);  // on == off: never high
  }
  if ((regs_[kMode2] & kInvrt) != 0U) {
    d = static_cast<uint16_t>(4096 - d);
  }
  return d;
}

// An IN pin is high when its channel is on for at least half the period.
double Pca9685Model::motor_drive(uint8_t port) const {
  Pins p;
  if (!port_pins(port, p)) {
    return 0.0;
  }
  const bool in1 = duty(p.in1) >= 2048;
  const bool in2 = duty(p.in2) >= 2048;
  const double pwm = duty(p.pwm) / 4096.0;
  if (in1 && !in2) {
    return pwm;
  }
  if (in2 && !in1) {
    return -pwm;
  }
  return 0.0;
}

bool Pca9685Model::motor_brake(uint8_t port) const {
  Pins p;
  if (!port_pins(port, p)) {
    return false;
  }
  return duty(p.in1) >= 2048 && duty(p.in2) >= 2048;
}

}  // namespace sim
}  // namespace tilde
