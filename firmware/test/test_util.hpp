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

// The verdict of a property loop: where a property first failed. A case checks it once
// after the loop instead of once per iteration, because PlatformIO's doctest runner
// prints every passing check and parses a case's output in time quadratic in its size.
struct FirstFail {
  long at = -1;    // iteration of the first failure; -1: none
  long item = -1;  // what failed in it (a joint, a byte index), -1 if nothing finer
  void note(bool ok, long iteration, long index = -1) {
    if (!ok && at < 0) {
      at = iteration;
      item = index;
    }
  }
  bool ok() const { return at < 0; }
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
