// Small deterministic helpers shared by the portable tests.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace test_util {

// xorshift32: the same sequence on every target.
struct Rng {
  uint32_t s;
  explicit Rng(uint32_t seed) : s(seed != 0U ? seed : 1U) {}
  uint32_t next() {
    s ^= s << 13U;
    s ^= s >> 17U;
    s ^= s << 5U;
    return s;
  }
  uint8_t byte() { return static_cast<uint8_t>(next() & 0xFFU); }
};

inline bool equal(const uint8_t* a, const uint8_t* b, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (a[i] != b[i]) {
      return false;
    }
  }
  return true;
}

}  // namespace test_util
