#include "protocol/frame.hpp"

#include "protocol/cobs.hpp"
#include "protocol/crc16.hpp"

namespace tilde {
namespace proto {
namespace {

// Copies up to k non-zero bytes and returns how many; stops before a zero. Out of
// line so the loop gets registers of its own, two bytes a step: it is the hot path.
__attribute__((noinline)) size_t copy_until_zero(const uint8_t* src, size_t k, uint8_t* dst) {
  size_t j = 0;
  for (; j + 1U < k; j += 2U) {
    const uint8_t a = src[j];
    const uint8_t b = src[j + 1U];
    if (a == 0U) {
      return j;
    }
    dst[j] = a;
    if (b == 0U) {
      return j + 1U;
    }
    dst[j + 1U] = b;
  }
  if (j < k && src[j] != 0U) {
    dst[j] = src[j];
    ++j;
  }
  return j;
}

}  // namespace

StreamDecoder::StreamDecoder()
    : buf_(), len_(0), code_left_(0), zero_pending_(false), discarding_(false), in_frame_(false),
      last_error_(DecodeError::NONE), counters_() {}

void StreamDecoder::reset_counters() { counters_ = DecodeCounters(); }

size_t StreamDecoder::feed(const uint8_t* data, size_t n, FrameView& out, bool& got) {
  got = false;
  // Work on locals so the hot loop keeps its state in registers.
  size_t len = len_;
  uint8_t code_left = code_left_;
  bool zero_pending = zero_pending_;
  bool discarding = discarding_;
  bool in_frame = in_frame_;
  size_t i = 0;
  while (i < n) {
    if (code_left != 0U && !discarding && len < kMaxFrame) {
      // Fast path: copy the rest of a COBS block, stopping at a delimiter. What
      // stops it (delimiter, code byte, full buffer) is handled byte-wise below.
      size_t k = n - i;
      if (k > code_left) {
        k = code_left;
      }
      if (k > kMaxFrame - len) {
        k = kMaxFrame - len;
      }
      const size_t j = copy_until_zero(data + i, k, buf_ + len);
      i += j;
      len += j;
      code_left = static_cast<uint8_t>(code_left - j);
      if (i == n) {
        break;
      }
    }
    const uint8_t b = data[i++];
    if (b == 0U) {
      if (in_frame) {
        len_ = len;
        DecodeError e = DecodeError::NONE;
        if (discarding) {
          e = DecodeError::TOO_LONG;
        } else if (code_left != 0U) {
          e = DecodeError::COBS;
        } else {
          e = finish(out);
        }
        len = 0;
        code_left = 0;
        zero_pending = false;
        discarding = false;
        in_frame = false;
        last_error_ = e;
        if (e == DecodeError::NONE) {
          got = true;
          break;
        }
        count(e);
      }
      continue;
    }
    in_frame = true;
    if (discarding) {
      continue;
    }
    if (code_left == 0U) {
      // A code byte: the previous block's implied zero becomes data now that more follows.
      if (zero_pending) {
        if (len >= kMaxFrame) {
          discarding = true;
          continue;
        }
        buf_[len++] = 0U;
      }
      code_left = static_cast<uint8_t>(b - 1U);
      zero_pending = b != 0xFFU;
      continue;
    }
    // Data byte with the buffer full: the frame is too long.
    discarding = true;
  }
  len_ = len;
  code_left_ = code_left;
  zero_pending_ = zero_pending;
  discarding_ = discarding;
  in_frame_ = in_frame;
  counters_.bytes += static_cast<uint32_t>(i);
  return i;
}

void StreamDecoder::count(DecodeError e) {
  switch (e) {
    case DecodeError::SHORT: ++counters_.err_short; break;
    case DecodeError::TOO_LONG: ++counters_.err_too_long; break;
    case DecodeError::COBS: ++counters_.err_cobs; break;
    case DecodeError::CRC: ++counters_.err_crc; break;
    case DecodeError::VERSION: ++counters_.err_version; break;
    case DecodeError::UNKNOWN_ID: ++counters_.err_unknown_id; break;
    case DecodeError::LENGTH: ++counters_.err_length; break;
    case DecodeError::NONE: break;
  }
}

DecodeError StreamDecoder::finish(FrameView& out) {
  const size_t len = len_;
  if (len < kHeaderSize + kCrcSize) {
    return DecodeError::SHORT;
  }
  const size_t body = len - kCrcSize;
  const uint16_t crc = static_cast<uint16_t>(static_cast<unsigned>(buf_[body]) | (static_cast<unsigned>(buf_[body + 1U]) << 8U));
  if (crc16(buf_, body) != crc) {
    return DecodeError::CRC;
  }
  if (buf_[0] != kProtocolVersion) {
    return DecodeError::VERSION;
  }
  const int size = payload_size(buf_[1]);
  if (size < 0) {
    return DecodeError::UNKNOWN_ID;
  }
  if (static_cast<size_t>(size) != body - kHeaderSize) {
    return DecodeError::LENGTH;
  }
  out.version = buf_[0];
  out.id = buf_[1];
  out.seq = static_cast<uint16_t>(static_cast<unsigned>(buf_[2]) | (static_cast<unsigned>(buf_[3]) << 8U));
  out.payload = buf_ + kHeaderSize;
  out.len = body - kHeaderSize;
  ++counters_.frames;
  return DecodeError::NONE;
}

// Frames are shorter than one COBS block (254 bytes), so a block never fills and the
// encoder below needs no 0xFF case.
static_assert(kMaxFrame < 254U, "frame encoder assumes frames shorter than one COBS block");

namespace {

// One byte into a COBS block being built: data, or the end of a block at a zero.
inline void cobs_put(uint8_t b, uint8_t*& code_ptr, uint8_t*& o, uint8_t& code) {
  if (b != 0U) {
    *o++ = b;
    ++code;
  } else {
    *code_ptr = code;
    code_ptr = o++;
    code = 1;
  }
}

}  // namespace

size_t encode_raw(uint8_t* raw, uint8_t id, uint16_t seq, size_t len, uint8_t* out, size_t cap) {
  if (len > kMaxPayload || cap < kHeaderSize + len + kCrcSize + 2U) {
    return 0;
  }
  raw[0] = kProtocolVersion;
  raw[1] = id;
  raw[2] = static_cast<uint8_t>(seq & 0xFFU);
  raw[3] = static_cast<uint8_t>(seq >> 8U);
  // One pass computes the CRC and COBS-encodes: on the AVR, half the cycles of two.
  uint16_t crc = kCrc16Init;
  uint8_t* code_ptr = out;
  uint8_t* o = out + 1;
  uint8_t code = 1;
  for (const uint8_t* p = raw; p != raw + kHeaderSize + len; ++p) {
    crc = crc16_step(crc, *p);
    cobs_put(*p, code_ptr, o, code);
  }
  cobs_put(static_cast<uint8_t>(crc & 0xFFU), code_ptr, o, code);
  cobs_put(static_cast<uint8_t>(crc >> 8U), code_ptr, o, code);
  *code_ptr = code;
  *o++ = 0U;
  return static_cast<size_t>(o - out);
}

size_t encode_frame(uint8_t id, uint16_t seq, const uint8_t* payload, size_t len, uint8_t* out, size_t cap) {
  if (len > kMaxPayload) {
    return 0;
  }
  uint8_t raw[kMaxFrame];
  for (size_t i = 0; i < len; ++i) {
    raw[kHeaderSize + i] = payload[i];
  }
  return encode_raw(raw, id, seq, len, out, cap);
}

}  // namespace proto
}  // namespace tilde
