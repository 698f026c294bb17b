// hal::I2cBus on the Arduino Wire library (SERCOM3 on the Feather M0: SDA 20, SCL 21).
#pragma once

#include <Wire.h>

#include "hal/i2c_bus.hpp"

namespace tilde {
namespace feather {

class WireBus : public hal::I2cBus {
 public:
  void begin(uint32_t clock_hz) {
    Wire.begin();
    Wire.setClock(clock_hz);
  }

  hal::I2cStatus write(uint8_t addr, const uint8_t* data, size_t n) override {
    Wire.beginTransmission(addr);
    if (Wire.write(data, n) != n) {
      return hal::I2cStatus::BUS_ERROR;  // Wire buffers 255 bytes: never a truncated write
    }
    return status(Wire.endTransmission(true));
  }

  hal::I2cStatus write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) override {
    if (wn > 0U) {
      Wire.beginTransmission(addr);
      if (Wire.write(w, wn) != wn) {
        return hal::I2cStatus::BUS_ERROR;
      }
      const hal::I2cStatus s = status(Wire.endTransmission(false));  // repeated START follows
      if (s != hal::I2cStatus::OK) {
        return s;
      }
    }
    // uint8_t on the SAMD core: 0 when the address is NACKed, else all rn bytes;
    // other cores may return fewer.
    const size_t got = Wire.requestFrom(addr, rn, true);
    if (got != rn) {
      return hal::I2cStatus::NACK_ADDR;
    }
    for (size_t i = 0; i < rn; ++i) {
      r[i] = static_cast<uint8_t>(Wire.read());
    }
    return hal::I2cStatus::OK;
  }

 private:
  // endTransmission(): 0 ok, 2 address NACK (on the SAMD core also a busy bus), 3 data
  // NACK (also a bus error there); 1, 4 and 5 (the AVR core's too long, other error and
  // timeout) are bus errors. The SAMD core 1.7.16 has no timeout: a chip holding SCL
  // low stalls the call as long as it does.
  static hal::I2cStatus status(uint8_t code) {
    switch (code) {
      case 0: return hal::I2cStatus::OK;
      case 2: return hal::I2cStatus::NACK_ADDR;
      case 3: return hal::I2cStatus::NACK_DATA;
      default: return hal::I2cStatus::BUS_ERROR;
    }
  }
};

}  // namespace feather
}  // namespace tilde
