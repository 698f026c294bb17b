#include "protocol/crc16.hpp"

#include "platform/rom.hpp"

namespace tilde {
namespace proto {
namespace {

constexpr uint16_t table_entry(uint16_t index) {
  uint16_t c = static_cast<uint16_t>(index << 8U);
  for (int bit = 0; bit < 8; ++bit) {
    const unsigned shifted = static_cast<unsigned>(c) << 1U;
    c = static_cast<uint16_t>((c & 0x8000U) != 0U ? (shifted ^ 0x1021U) : shifted);
  }
  return c;
}

// kPair[i]: byte i through the register and then 8 zero bits, so two bytes take one
// step (slicing-by-2). The byte table, kCrc16Table below, serves both forms.
struct PairTable {
  uint16_t v[256];
  constexpr PairTable() : v() {
    for (uint16_t i = 0; i < 256U; ++i) {
      const uint16_t t = table_entry(i);
      v[i] = static_cast<uint16_t>((t << 8U) ^ table_entry(static_cast<uint16_t>(t >> 8U)));
    }
  }
};

// In flash on every target (tables in RAM would cost the AVR a sixth of its 8 KB).
constexpr PairTable kPairTable TILDE_ROM{};
constexpr const uint16_t* kPair = kPairTable.v;

}  // namespace

// The byte table, with external linkage so crc16_step() can be inlined.
const uint16_t kCrc16Table[256] TILDE_ROM = {
#define TILDE_CRC_ROW(i) table_entry(i), table_entry(i + 1), table_entry(i + 2), table_entry(i + 3)
#define TILDE_CRC_16(i) TILDE_CRC_ROW(i), TILDE_CRC_ROW(i + 4), TILDE_CRC_ROW(i + 8), TILDE_CRC_ROW(i + 12)
    TILDE_CRC_16(0),   TILDE_CRC_16(16),  TILDE_CRC_16(32),  TILDE_CRC_16(48),  TILDE_CRC_16(64),  TILDE_CRC_16(80),
    TILDE_CRC_16(96),  TILDE_CRC_16(112), TILDE_CRC_16(128), TILDE_CRC_16(144), TILDE_CRC_16(160), TILDE_CRC_16(176),
    TILDE_CRC_16(192), TILDE_CRC_16(208), TILDE_CRC_16(224), TILDE_CRC_16(240),
#undef TILDE_CRC_16
#undef TILDE_CRC_ROW
};

uint16_t crc16_update_table(uint16_t crc, const uint8_t* data, size_t n) {
  const uint8_t* end = data + n;
  for (const uint8_t* pair_end = data + (n & ~static_cast<size_t>(1U)); data != pair_end; data += 2) {
    const unsigned hi = (static_cast<unsigned>(crc) >> 8U) ^ data[0];
    const unsigned lo = (static_cast<unsigned>(crc) & 0xFFU) ^ data[1];
    crc = static_cast<uint16_t>(rom_u16(&kPair[hi]) ^ rom_u16(&kCrc16Table[lo]));
  }
  if (data != end) {
    crc = static_cast<uint16_t>((crc << 8U) ^ rom_u16(&kCrc16Table[(crc >> 8U) ^ *data]));
  }
  return crc;
}

uint16_t crc16_update_compact(uint16_t crc, const uint8_t* data, size_t n) {
  const uint8_t* end = data + n;
  while (data != end) {
    uint8_t x = static_cast<uint8_t>((crc >> 8U) ^ *data++);
    x = static_cast<uint8_t>(x ^ (x >> 4U));
    crc = static_cast<uint16_t>((crc << 8U) ^ (static_cast<uint16_t>(x) << 12U) ^ (static_cast<uint16_t>(x) << 5U) ^ x);
  }
  return crc;
}

}  // namespace proto
}  // namespace tilde
