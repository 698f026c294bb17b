#include "protocol/crc16.hpp"

namespace tilde {
namespace proto {
namespace {

constexpr uint16_t table_entry(uint16_t index) {
  uint16_t c = static_cast<uint16_t>(index << 8U);
  for (int bit = 0; bit < 8; ++bit) {
    c = (c & 0x8000U) != 0U ? static_cast<uint16_t>((c << 1U) ^ 0x1021U) : static_cast<uint16_t>(c << 1U);
  }
  return c;
}

struct Table {
  uint16_t v[256];
  constexpr Table() : v() {
    for (uint16_t i = 0; i < 256U; ++i) {
      v[i] = table_entry(i);
    }
  }
};

constexpr Table kTable{};

}  // namespace

uint16_t crc16_update_table(uint16_t crc, const uint8_t* data, size_t n) {
  const uint8_t* end = data + n;
  while (data != end) {
    crc = static_cast<uint16_t>((crc << 8U) ^ kTable.v[(crc >> 8U) ^ *data++]);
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
