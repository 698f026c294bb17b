// The I2C bus as the portable drivers see it. A board implements it (Arduino Wire on
// the Feather, a timed model of the chips in the virtual DeltaHand, a scripted bus in
// tests). Each call is one whole transaction: it returns when the bus is free again,
// so it blocks for its bus time only (about 0.1 ms at 400 kHz) and never waits on a chip.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {
namespace hal {

enum class I2cStatus : uint8_t {
  OK = 0,
  NACK_ADDR = 1,  // nobody answered the address: chip absent, unpowered or hung
  NACK_DATA = 2,  // the chip refused a data byte
  BUS_ERROR = 3,  // arbitration lost, SDA/SCL stuck, or a timeout
};

class I2cBus {
 public:
  // START, addr+W, data[0..n), STOP.
  virtual I2cStatus write(uint8_t addr, const uint8_t* data, size_t n) = 0;
  // START, addr+W, w[0..wn), repeated START, addr+R, r[0..rn) (the last byte NACKed), STOP.
  // With wn == 0 it is a plain read: START, addr+R, r[0..rn), STOP.
  virtual I2cStatus write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) = 0;

 protected:
  ~I2cBus() = default;
};

}  // namespace hal
}  // namespace tilde
