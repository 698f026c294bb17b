// NXP PCA9685: 16-channel, 12-bit PWM on I2C. The driver keeps a shadow of the 64
// LED registers and a copy of what the chip holds; set_*() edit the shadow only, and
// flush_step() sends what changed, one auto-increment write per transaction. Runs of
// changed bytes separated by at most kMergeGap unchanged bytes go in one write
// (re-sending a few bytes costs less than another START, address and register byte).
// A chip that lost power comes back asleep with auto-increment off, where LED writes
// do nothing useful: read_mode1() tells it, and the setup sequence puts it right.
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

  // MODE1 once set up: awake, auto-increment, no ALLCALL (bit 7, RESTART, ignored: it
  // is no sign of a reset). After a power-on reset it reads 0x11.
  static constexpr uint8_t kMode1SetUp = 0x20;
  static constexpr uint8_t kMode1Restart = 0x80;

  enum class Setup : uint8_t { BUSY, DONE, FAILED };

  Pca9685(hal::I2cBus& bus, uint8_t addr);

  // The setup sequence, one transaction per setup_step(), from whatever state the chip
  // is in (running, or power-on reset: asleep, auto-increment off):
  //   ALL_LED_OFF_H full off (one byte, so auto-increment does not matter: outputs off
  //   at once), MODE1 = SLEEP | AI, PRE_SCALE for pwm_hz (25 MHz oscillator; writable
  //   asleep only), MODE2 = OUTDRV (totem pole), every LED register off while asleep
  //   (levels low in their encoding: 30 + 30 + 4 bytes), MODE1 = AI (awake), then
  //   MODE1 read back: DONE when it reads kMode1SetUp.
  // FAILED: a transfer failed (setup_error()) or MODE1 read back wrong (setup_error()
  // OK, mode1() the byte); start again to retry.
  void start_setup(uint16_t pwm_hz);
  Setup setup_step();
  hal::I2cStatus setup_error() const { return setup_error_; }
  // The whole sequence at once (boot): true when set up.
  bool begin(uint16_t pwm_hz);

  // The health check: one MODE1 read (pointer + 1 byte). OK with mode1() the byte.
  hal::I2cStatus read_mode1();
  uint8_t mode1() const { return mode1_; }
  static bool set_up(uint8_t mode1) { return (mode1 & static_cast<uint8_t>(~kMode1Restart)) == kMode1SetUp; }

  // duty 0 = full off (OFF_H bit 4), kFull = full on (ON_H bit 4), else ON = 0, OFF = duty.
  void set_duty(uint8_t channel, uint16_t duty);
  // A channel used as a logic level (the TB6612 inputs): ON_H keeps its full-on bit and
  // OFF_H's full-off bit (which takes precedence) switches it, so a flip is one byte.
  // The setup sequence sends such a channel low, in this encoding.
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
  hal::I2cStatus write_reg(uint8_t reg, uint8_t value);

  uint8_t prescale_ = 0;
  uint8_t phase_ = 0;  // the setup step due next (kPhase* in the .cpp), 0: none
  uint8_t mode1_ = 0;
  hal::I2cStatus setup_error_ = hal::I2cStatus::OK;
};

}  // namespace drivers
}  // namespace tilde
