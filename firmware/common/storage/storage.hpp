// Non-volatile storage as the portable code sees it: the Mega's EEPROM, a file in
// the simulators, a RAM array in tests.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {

class Storage {
 public:
  virtual bool read(uint16_t addr, uint8_t* data, size_t n) = 0;
  virtual bool write(uint16_t addr, const uint8_t* data, size_t n) = 0;

 protected:
  ~Storage() = default;
};

}  // namespace tilde
