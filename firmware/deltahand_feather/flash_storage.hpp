// Storage in the SAMD21's own flash (it has no EEPROM): two 256-byte rows reserved
// in the image, rewritten through the NVM controller. A write reads the row into RAM,
// changes it, erases the row and programs its four 64-byte pages. A power cut during
// a write loses that record only: the record CRC makes it read as absent, and the
// board falls back to defaults (and says so).
#pragma once

#include <stdint.h>
#include <string.h>

#include "storage/storage.hpp"

namespace tilde {
namespace feather {

constexpr size_t kRowBytes = 256;  // 4 pages of 64 bytes
constexpr size_t kPageBytes = 64;
constexpr size_t kFlashBytes = 2 * kRowBytes;

class FlashStorage : public Storage {
 public:
  bool read(uint16_t addr, uint8_t* data, size_t n) override {
    if (static_cast<size_t>(addr) + n > kFlashBytes) {
      return false;
    }
    memcpy(data, area() + addr, n);
    return true;
  }

  bool write(uint16_t addr, const uint8_t* data, size_t n) override {
    if (static_cast<size_t>(addr) + n > kFlashBytes) {
      return false;
    }
    while (n > 0U) {
      const size_t row = addr / kRowBytes;
      const size_t off = addr % kRowBytes;
      const size_t chunk = n < kRowBytes - off ? n : kRowBytes - off;
      memcpy(row_, area() + row * kRowBytes, kRowBytes);
      memcpy(row_ + off, data, chunk);
      program_row(area() + row * kRowBytes);
      if (memcmp(area() + row * kRowBytes + off, data, chunk) != 0) {
        return false;  // verify
      }
      addr = static_cast<uint16_t>(addr + chunk);
      data += chunk;
      n -= chunk;
    }
    return true;
  }

 private:
  // The rows and the NVM controller, in samd_flash.cpp (a host test links RAM fakes).
  static const uint8_t* area();
  // Erases the row at dst and programs it with row_.
  void program_row(const uint8_t* dst);

  uint8_t row_[kRowBytes];
};

}  // namespace feather
}  // namespace tilde
