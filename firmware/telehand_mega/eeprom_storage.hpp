// Storage on the Mega's 4 KB EEPROM (avr-libc); writes skip unchanged bytes.
#pragma once

#include <avr/eeprom.h>

#include "storage/storage.hpp"

namespace tilde {
namespace telehand_mega {

class EepromStorage final : public Storage {
 public:
  static constexpr uint16_t kSize = 4096;
  bool read(uint16_t addr, uint8_t* data, size_t n) override {
    if (static_cast<uint32_t>(addr) + n > kSize) {
      return false;
    }
    eeprom_read_block(data, reinterpret_cast<const void*>(addr), n);
    return true;
  }
  bool write(uint16_t addr, const uint8_t* data, size_t n) override {
    if (static_cast<uint32_t>(addr) + n > kSize) {
      return false;
    }
    eeprom_update_block(data, reinterpret_cast<void*>(addr), n);
    return true;
  }
};

}  // namespace telehand_mega
}  // namespace tilde
