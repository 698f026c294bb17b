#include "drivers/pca9685.hpp"

namespace tilde {
namespace drivers {
namespace {

constexpr uint8_t kMode1Sleep = 0x10;
constexpr uint8_t kMode1Ai = 0x20;
constexpr uint8_t kMode2Outdrv = 0x04;  // totem-pole outputs
static_assert(Pca9685::kMode1SetUp == kMode1Ai, "set up: awake with auto-increment, nothing else");
constexpr uint8_t kFullBit = 0x10;      // bit 4 of LEDn_ON_H / LEDn_OFF_H

// The setup sequence's steps, in order (Pca9685::phase_).
constexpr uint8_t kPhaseNone = 0;
constexpr uint8_t kPhaseAllOff = 1;
constexpr uint8_t kPhaseSleep = 2;
constexpr uint8_t kPhasePrescale = 3;
constexpr uint8_t kPhaseMode2 = 4;
constexpr uint8_t kPhaseLeds = 5;
constexpr uint8_t kPhaseWake = 6;
constexpr uint8_t kPhaseVerify = 7;

// PRE_SCALE = round(25 MHz / (4096 * hz)) - 1, within the chip's 3..255. Called from
// start_setup() only (at boot and when a chip is set up again, never per cycle).
uint8_t prescale_for(uint16_t pwm_hz) {
  if (pwm_hz == 0U) {
    return 255;
  }
  const uint32_t osc = 25000000UL;
  const uint32_t div = static_cast<uint32_t>(pwm_hz) * 4096U;
  const uint32_t rounded = (osc + div / 2U) / div;
  if (rounded < 4U) {
    return 3;
  }
  if (rounded > 256U) {
    return 255;
  }
  return static_cast<uint8_t>(rounded - 1U);
}

}  // namespace

Pca9685::Pca9685(hal::I2cBus& bus, uint8_t addr) : bus_(bus), addr_(addr) {
  for (uint8_t ch = 0; ch < kChannels; ++ch) {
    if ((levels_ & (1U << ch)) != 0U) {
      set_level(ch, false);
    } else {
      set_duty(ch, 0);
    }
  }
  invalidate();  // nothing is known of the chip until it is set up or flushed
}

void Pca9685::set_duty(uint8_t channel, uint16_t duty) {
  if (channel >= kChannels) {
    return;
  }
  uint8_t* r = &shadow_[4U * channel];
  if (duty == 0U) {
    r[0] = 0;
    r[1] = 0;
    r[2] = 0;
    r[3] = kFullBit;  // full off
  } else if (duty >= kFull) {
    r[0] = 0;
    r[1] = kFullBit;  // full on
    r[2] = 0;
    r[3] = 0;
  } else {
    r[0] = 0;
    r[1] = 0;
    r[2] = static_cast<uint8_t>(duty & 0xFFU);
    r[3] = static_cast<uint8_t>(duty >> 8);
  }
}

void Pca9685::set_level(uint8_t channel, bool high) {
  if (channel >= kChannels) {
    return;
  }
  levels_ = static_cast<uint16_t>(levels_ | (1U << channel));
  uint8_t* r = &shadow_[4U * channel];
  r[0] = 0;
  r[1] = kFullBit;
  r[2] = 0;
  r[3] = high ? 0U : kFullBit;
}

void Pca9685::invalidate() {
  for (uint8_t i = 0; i < sizeof unknown_; ++i) {
    unknown_[i] = 0xFF;
  }
}

void Pca9685::start_setup(uint16_t pwm_hz) {
  invalidate();  // whatever happens next, the chip's LED registers are not trusted
  prescale_ = prescale_for(pwm_hz);
  phase_ = kPhaseAllOff;
  setup_error_ = hal::I2cStatus::OK;
  // Every output off in the shadow: what the LED phase writes.
  for (uint8_t ch = 0; ch < kChannels; ++ch) {
    if ((levels_ & (1U << ch)) != 0U) {
      set_level(ch, false);
    } else {
      set_duty(ch, 0);
    }
  }
}

hal::I2cStatus Pca9685::write_reg(uint8_t reg, uint8_t value) {
  const uint8_t msg[2] = {reg, value};
  return bus_.write(addr_, msg, sizeof msg);
}

Pca9685::Setup Pca9685::setup_step() {
  hal::I2cStatus st = hal::I2cStatus::OK;
  bool sent = false;
  switch (phase_) {
    case kPhaseAllOff: st = write_reg(kRegAllLedOffH, kFullBit); break;
    case kPhaseSleep: st = write_reg(kRegMode1, static_cast<uint8_t>(kMode1Sleep | kMode1Ai)); break;
    case kPhasePrescale: st = write_reg(kRegPrescale, prescale_); break;
    case kPhaseMode2: st = write_reg(kRegMode2, kMode2Outdrv); break;
    case kPhaseLeds: st = flush_step(sent); break;
    case kPhaseWake: st = write_reg(kRegMode1, kMode1SetUp); break;
    case kPhaseVerify: st = read_mode1(); break;
    default: return Setup::FAILED;  // not started
  }
  if (st != hal::I2cStatus::OK) {
    setup_error_ = st;
    phase_ = kPhaseNone;
    return Setup::FAILED;
  }
  if (phase_ == kPhaseVerify) {
    phase_ = kPhaseNone;
    return set_up(mode1_) ? Setup::DONE : Setup::FAILED;
  }
  if (phase_ != kPhaseLeds || !dirty()) {
    ++phase_;
  }
  return Setup::BUSY;
}

bool Pca9685::begin(uint16_t pwm_hz) {
  start_setup(pwm_hz);
  Setup r = Setup::BUSY;
  while (r == Setup::BUSY) {
    r = setup_step();
  }
  return r == Setup::DONE;
}

hal::I2cStatus Pca9685::read_mode1() {
  const uint8_t reg = kRegMode1;
  uint8_t v = 0;
  const hal::I2cStatus st = bus_.write_read(addr_, &reg, 1, &v, 1);
  if (st == hal::I2cStatus::OK) {
    mode1_ = v;
  }
  return st;
}

bool Pca9685::dirty() const {
  for (uint8_t i = 0; i < sizeof unknown_; ++i) {
    if (unknown_[i] != 0U) {
      return true;
    }
  }
  for (uint8_t i = 0; i < kLedBytes; ++i) {
    if (shadow_[i] != chip_[i]) {
      return true;
    }
  }
  return false;
}

hal::I2cStatus Pca9685::all_off() {
  const uint8_t msg[2] = {kRegAllLedOffH, 0x10};
  const hal::I2cStatus st = bus_.write(addr_, msg, sizeof msg);
  if (st == hal::I2cStatus::OK) {
    for (uint8_t ch = 0; ch < kChannels; ++ch) {
      chip_[4U * ch + 3U] = 0x10;  // what the chip now holds in LEDn_OFF_H
    }
  }
  return st;
}

hal::I2cStatus Pca9685::flush_step(bool& sent) {
  sent = false;
  // The lowest dirty byte: unknown on the chip, or different from what it holds.
  uint8_t first = kLedBytes;
  for (uint8_t i = 0; i < kLedBytes; ++i) {
    if ((unknown_[i >> 3] & (1U << (i & 7U))) != 0U || shadow_[i] != chip_[i]) {
      first = i;
      break;
    }
  }
  if (first == kLedBytes) {
    return hal::I2cStatus::OK;
  }
  // Extend over dirty bytes, and over gaps of at most kMergeGap clean bytes that are
  // followed by a dirty one; never beyond kMaxRun data bytes.
  uint8_t end = static_cast<uint8_t>(first + 1U);  // one past the last byte sent
  uint8_t i = end;
  while (i < kLedBytes && i - first < kMaxRun) {
    const bool d = (unknown_[i >> 3] & (1U << (i & 7U))) != 0U || shadow_[i] != chip_[i];
    if (d) {
      ++i;
      end = i;
      continue;
    }
    // A clean byte: look for the next dirty one within kMergeGap.
    uint8_t gap = 1;
    while (gap <= kMergeGap && i + gap < kLedBytes) {
      const uint8_t k = static_cast<uint8_t>(i + gap);
      if ((unknown_[k >> 3] & (1U << (k & 7U))) != 0U || shadow_[k] != chip_[k]) {
        break;
      }
      ++gap;
    }
    if (gap > kMergeGap || i + gap >= kLedBytes || i + gap + 1 - first > kMaxRun) {
      break;  // no dirty byte close enough, or it would not fit this write
    }
    i = static_cast<uint8_t>(i + gap + 1);
    end = i;
  }

  uint8_t buf[1 + kMaxRun];
  const uint8_t n = static_cast<uint8_t>(end - first);
  buf[0] = static_cast<uint8_t>(kRegLed0 + first);
  for (uint8_t k = 0; k < n; ++k) {
    buf[1U + k] = shadow_[first + k];
  }
  sent = true;
  const hal::I2cStatus st = bus_.write(addr_, buf, static_cast<size_t>(n) + 1U);
  if (st == hal::I2cStatus::OK) {
    for (uint8_t k = first; k < end; ++k) {
      chip_[k] = shadow_[k];
      unknown_[k >> 3] = static_cast<uint8_t>(unknown_[k >> 3] & ~(1U << (k & 7U)));
    }
  }
  return st;
}

}  // namespace drivers
}  // namespace tilde
