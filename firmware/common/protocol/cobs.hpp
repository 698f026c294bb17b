// Consistent Overhead Byte Stuffing, block form (no delimiter). Byte-compatible with
// the Python `cobs` package: a final block of exactly 254 non-zero bytes is written
// as 0xFF plus the bytes, with no trailing 0x01; the decoder accepts either form.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {
namespace proto {

// Worst-case encoded size of n bytes. Frames are shorter than one block, so the
// division (a library call on the AVR) is skipped on the hot path.
constexpr size_t cobs_max_encoded(size_t n) { return n < 254U ? n + 1U : n + (n + 253U) / 254U; }

// Encodes n bytes into out. Returns the encoded length, or 0 when cap is too small.
size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t cap);

// Decodes one block without its delimiter. Returns false on malformed input (a zero
// byte, or a code that runs past the end) or when the result does not fit cap.
bool cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t& out_len);

}  // namespace proto
}  // namespace tilde
