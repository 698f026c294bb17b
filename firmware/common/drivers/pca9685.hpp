// NXP PCA9685: 16-channel, 12-bit PWM on I2C. The driver keeps a shadow of the 64
// LED registers and a copy of what the chip holds; set_*() edit the shadow only, and
// flush_step() sends what changed, one auto-increment write per transaction. Runs of
// changed bytes separated by at most kMergeGap unchanged bytes go in one write
// (re-sending a few bytes costs less than another START, address and register byte).
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "hal/i2c_bus.hpp"

namespace tilde {
namespace drivers {

class Pca9685 {
 public:
  static constexpr uint8_t kRegMode1 = 0x00;
  static constexpr uint8_t kRegMode2 = 0x01;
  static constexpr uint8_t kRegLed0 = 0x06;  // LEDn_ON_L at 0x06 + 4n, then ON_H, OFF_L, OFF_H
  static constexpr uint8_t kRegPrescale = 0xFE;
  static constexpr uint8_t kRegAllLedOffH = 0xFD;
  static constexpr uint8_t kChannels = 16;
  static constexpr uint8_t kLedBytes = 4 * kChannels;
  static constexpr uint8_t kMergeGap = 2;  // unchanged bytes worth re-sending to join two runs
  static constexpr uint8_t kMaxRun = 30;   // data bytes per write (fits a 32-byte Wire buffer)
  static constexpr uint16_t kFull = 4096;  // duty meaning always on

  Pca9685(hal::I2cBus& bus, uint8_t addr);

  // Configures the chip (sleep, prescaler for pwm_hz from the 25 MHz oscillator,
  // wake with auto-increment, totem-pole outputs) and sends every output off. Several
  // transactions; called at boot and to recover from a fault.
  hal::I2cStatus begin(uint16_t pwm_hz);

  // duty 0 = full off (OFF_H bit 4), kFull = full on (ON_H bit 4), else ON = 0, OFF = duty.
  void set_duty(uint8_t channel, uint16_t duty);
  // A channel used as a logic level (the TB6612 inputs): ON_H keeps its full-on bit and
  // OFF_H's full-off bit (which takes precedence) switches it, so a flip is one byte.
  // begin() sends such a channel low, in this encoding.
  void set_level(uint8_t channel, bool high);

  // Sends one write of changed registers (the lowest run first); sent = false when
  // nothing was dirty. On an error the run stays dirty.
  hal::I2cStatus flush_step(bool& sent);
  bool dirty() const;
  // Forgets what the chip holds, so the next flushes rewrite every LED register.
  void invalidate();
  // Every output full off in one 2-byte write (ALL_LED_OFF_H bit 4, which the chip
  // copies into all 16 LEDn_OFF_H): the estop path. The shadow is left as it is.
  hal::I2cStatus all_off();

  uint8_t addr() const { return addr_; }
  // The shadow, register order from LED0_ON_L (for tests).
  const uint8_t* shadow() const { return shadow_; }

 private:
  hal::I2cBus& bus_;
  uint8_t addr_;
  uint8_t shadow_[kLedBytes] = {};
  uint8_t chip_[kLedBytes] = {};
  uint8_t unknown_[kLedBytes / 8] = {};  // bit per byte whose chip value is unknown
  uint16_t levels_ = 0;                   // channels used as levels (set_level)
};

}  // namespace drivers
}  // namespace tilde
