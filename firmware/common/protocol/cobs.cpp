#include "protocol/cobs.hpp"

namespace tilde {
namespace proto {

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t cap) {
  if (cap < cobs_max_encoded(n)) {
    return 0;
  }
  // Pointer walk: on the AVR, size_t indexing cost twice as much.
  const uint8_t* const end = in + n;
  uint8_t* code_ptr = out;
  uint8_t* o = out + 1;
  uint8_t code = 1;
  while (in != end) {
    const uint8_t b = *in++;
    if (b == 0U) {
      *code_ptr = code;
      code_ptr = o++;
      code = 1;
      continue;
    }
    *o++ = b;
    ++code;
    if (code == 0xFFU && in != end) {
      *code_ptr = code;
      code_ptr = o++;
      code = 1;
    }
  }
  *code_ptr = code;
  return static_cast<size_t>(o - out);
}

bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t& out_len) {
  size_t o = 0;
  size_t i = 0;
  while (i < n) {
    const uint8_t code = in[i++];
    if (code == 0U) {
      return false;
    }
    const size_t run = static_cast<size_t>(code) - 1U;
    if (run > n - i || o + run > cap) {
      return false;
    }
    for (size_t k = 0; k < run; ++k) {
      const uint8_t b = in[i++];
      if (b == 0U) {
        return false;
      }
      out[o++] = b;
    }
    if (code != 0xFFU && i < n) {
      if (o >= cap) {
        return false;
      }
      out[o++] = 0U;
    }
  }
  out_len = o;
  return true;
}

}  // namespace proto
}  // namespace tilde
