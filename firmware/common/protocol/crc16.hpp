// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
// Check value on ASCII "123456789" is 0x29B1. Python computes the same with
// binascii.crc_hqx(data, 0xFFFF).
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {
namespace proto {

constexpr uint16_t kCrc16Init = 0xFFFFU;
constexpr uint16_t kCrc16Check = 0x29B1U;

// Table-driven, two bytes a step: fastest on ARM, where the 1 KB of tables sit in flash.
uint16_t crc16_update_table(uint16_t crc, const uint8_t* data, size_t n);
// Table-free byte-wise form: no RAM cost, so it is the choice on the AVR.
uint16_t crc16_update_compact(uint16_t crc, const uint8_t* data, size_t n);

inline uint16_t crc16_update(uint16_t crc, const uint8_t* data, size_t n) {
#if defined(__AVR__)
  return crc16_update_compact(crc, data, n);
#else
  return crc16_update_table(crc, data, n);
#endif
}

inline uint16_t crc16(const uint8_t* data, size_t n) { return crc16_update(kCrc16Init, data, n); }

}  // namespace proto
}  // namespace tilde
