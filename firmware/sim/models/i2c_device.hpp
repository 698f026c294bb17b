// A chip on the simulated I2C bus, at the register level. The bus calls it once per
// phase of a transaction, stamped with the simulated time at the end of that phase.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {
namespace sim {

class I2cDevice {
 public:
  // Address + W and `n` bytes. Return false to NACK (the bus reports NACK_DATA, or
  // NACK_ADDR when the device does not answer at all; see SimI2cBus::set_present).
  virtual bool on_write(const uint8_t* data, size_t n, uint64_t t_ns) = 0;
  // Address + R: fill `n` bytes.
  virtual void on_read(uint8_t* data, size_t n, uint64_t t_ns) = 0;
  // False while the chip cannot answer (unpowered): the bus NACKs its address.
  virtual bool answers() const { return true; }

 protected:
  ~I2cDevice() = default;
};

}  // namespace sim
}  // namespace tilde
