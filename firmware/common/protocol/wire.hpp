// Explicit little-endian packing. Never cast a struct onto the wire: int is 16 bits
// on the AVR and 32 on ARM, and structs pad differently. Every shift below is done
// in an unsigned type at least as wide as the result, so no int promotion overflows.
#pragma once

#include <stdint.h>
#include <string.h>

namespace tilde {
namespace proto {

inline uint8_t* put_u8(uint8_t* p, uint8_t v) {
  p[0] = v;
  return p + 1;
}
inline uint8_t* put_i8(uint8_t* p, int8_t v) { return put_u8(p, static_cast<uint8_t>(v)); }
inline uint8_t* put_u16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v & 0xFFU);
  p[1] = static_cast<uint8_t>(v >> 8U);
  return p + 2;
}
inline uint8_t* put_i16(uint8_t* p, int16_t v) { return put_u16(p, static_cast<uint16_t>(v)); }
inline uint8_t* put_u32(uint8_t* p, uint32_t v) {
  p[0] = static_cast<uint8_t>(v & 0xFFUL);
  p[1] = static_cast<uint8_t>((v >> 8U) & 0xFFUL);
  p[2] = static_cast<uint8_t>((v >> 16U) & 0xFFUL);
  p[3] = static_cast<uint8_t>(v >> 24U);
  return p + 4;
}
inline uint8_t* put_i32(uint8_t* p, int32_t v) { return put_u32(p, static_cast<uint32_t>(v)); }
inline uint8_t* put_u64(uint8_t* p, uint64_t v) {
  p = put_u32(p, static_cast<uint32_t>(v & 0xFFFFFFFFULL));
  return put_u32(p, static_cast<uint32_t>(v >> 32U));
}
inline uint8_t* put_i64(uint8_t* p, int64_t v) { return put_u64(p, static_cast<uint64_t>(v)); }

inline uint8_t get_u8(const uint8_t* p) { return p[0]; }
inline int8_t get_i8(const uint8_t* p) { return static_cast<int8_t>(p[0]); }
inline uint16_t get_u16(const uint8_t* p) {
  return static_cast<uint16_t>(static_cast<unsigned>(p[0]) | (static_cast<unsigned>(p[1]) << 8U));
}
inline int16_t get_i16(const uint8_t* p) { return static_cast<int16_t>(get_u16(p)); }
inline uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8U) | (static_cast<uint32_t>(p[2]) << 16U) |
         (static_cast<uint32_t>(p[3]) << 24U);
}
inline int32_t get_i32(const uint8_t* p) { return static_cast<int32_t>(get_u32(p)); }
inline uint64_t get_u64(const uint8_t* p) {
  return static_cast<uint64_t>(get_u32(p)) | (static_cast<uint64_t>(get_u32(p + 4)) << 32U);
}
inline int64_t get_i64(const uint8_t* p) { return static_cast<int64_t>(get_u64(p)); }

}  // namespace proto
}  // namespace tilde
