// TI ADS1015: 12-bit, 4 single-ended inputs, up to 3300 samples/s, on I2C.
// Non-blocking: start() begins a single-shot conversion and returns, ready() asks the
// chip whether it has finished, read() fetches the result. Nothing here waits.
//
// Bus cost per operation (address byte included): start 4 bytes (pointer 0x01 +
// config word), ready 5 (pointer 0x01, repeated START, 2 bytes), read 5 (pointer
// 0x00, repeated START, 2 bytes).
#pragma once

#include <stdint.h>

#include "hal/i2c_bus.hpp"

namespace tilde {
namespace drivers {

class Ads1015 {
 public:
  // PGA full-scale ranges (config bits 11:9).
  enum class Pga : uint8_t { FS_6144 = 0, FS_4096 = 1, FS_2048 = 2, FS_1024 = 3, FS_512 = 4, FS_256 = 5 };
  // Data rates (config bits 7:5); 6 and 7 are both 3300 SPS.
  enum class Rate : uint8_t { SPS_128 = 0, SPS_250 = 1, SPS_490 = 2, SPS_920 = 3, SPS_1600 = 4, SPS_2400 = 5, SPS_3300 = 6 };

  static constexpr uint8_t kRegConversion = 0x00;
  static constexpr uint8_t kRegConfig = 0x01;

  Ads1015(hal::I2cBus& bus, uint8_t addr, Pga pga = Pga::FS_4096, Rate rate = Rate::SPS_3300);

  // Single-shot conversion of AIN`channel` (0..3) against GND: writes the config
  // register with OS = 1, the mux, PGA, data rate, single-shot mode, comparator off.
  hal::I2cStatus start(uint8_t channel);
  // Reads the config register; done = OS bit (1: no conversion in progress).
  hal::I2cStatus ready(bool& done);
  // Reads the conversion register: the 12-bit result, sign-extended (counts).
  hal::I2cStatus read(int16_t& counts);

  // The config word start() writes for `channel`.
  uint16_t config_word(uint8_t channel) const;
  // Worst-case time from the end of start() to the result: one sample period at the
  // data rate, +10 % (the datasheet's rate tolerance), plus 25 us wake-up.
  uint32_t conversion_us() const;
  uint8_t addr() const { return addr_; }

 private:
  hal::I2cBus& bus_;
  uint8_t addr_;
  Pga pga_;
  Rate rate_;
  uint16_t conversion_us_;  // conversion_us(), computed once at construction
};

}  // namespace drivers
}  // namespace tilde
