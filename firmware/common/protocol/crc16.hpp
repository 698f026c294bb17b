// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
// Check value on ASCII "123456789" is 0x29B1. Python computes the same with
// binascii.crc_hqx(data, 0xFFFF).
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "platform/rom.hpp"

namespace tilde {
namespace proto {

constexpr uint16_t kCrc16Init = 0xFFFFU;
constexpr uint16_t kCrc16Check = 0x29B1U;

// Table-driven, two bytes a step: fastest on ARM, where the 1 KB of tables sit in flash.
uint16_t crc16_update_table(uint16_t crc, const uint8_t* data, size_t n);
// Table-free byte-wise form: no RAM cost, so it is the choice on the AVR.
uint16_t crc16_update_compact(uint16_t crc, const uint8_t* data, size_t n);

// The table form on every target: on the AVR the tables sit in flash and are read
// with LPM, which measured faster than the compact form or avr-libc's xmodem step.
inline uint16_t crc16_update(uint16_t crc, const uint8_t* data, size_t n) { return crc16_update_table(crc, data, n); }

inline uint16_t crc16(const uint8_t* data, size_t n) { return crc16_update(kCrc16Init, data, n); }

// The byte table (in flash on every target), for the inline step below.
extern const uint16_t kCrc16Table[256] TILDE_ROM;

// One byte through the table: the frame encoder folds this into its COBS pass.
inline uint16_t crc16_step(uint16_t crc, uint8_t b) {
  return static_cast<uint16_t>((crc << 8U) ^ rom_u16(&kCrc16Table[static_cast<uint8_t>(crc >> 8U) ^ b]));
}

}  // namespace proto
}  // namespace tilde
