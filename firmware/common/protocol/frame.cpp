#include "protocol/frame.hpp"

#include "protocol/cobs.hpp"
#include "protocol/crc16.hpp"

namespace tilde {
namespace proto {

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
    const uint8_t b = data[i++];
    if (b == 0U) {
      if (in_frame) {
        len_ = len;
        const bool cobs_ok = code_left == 0U;
        DecodeError e = DecodeError::NONE;
        if (discarding) {
          e = DecodeError::TOO_LONG;
        } else if (!cobs_ok) {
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
    if (len >= kMaxFrame) {
      discarding = true;
      continue;
    }
    buf_[len++] = b;
    --code_left;
  }
  len_ = len;
  code_left_ = code_left;
  zero_pending_ = zero_pending;
  discarding_ = discarding;
  in_frame_ = in_frame;
  counters_.bytes += static_cast<uint32_t>(i);
  return i;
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

size_t encode_frame(uint8_t id, uint16_t seq, const uint8_t* payload, size_t len, uint8_t* out, size_t cap) {
  if (len > kMaxPayload) {
    return 0;
  }
  uint8_t raw[kMaxFrame];
  raw[0] = kProtocolVersion;
  raw[1] = id;
  raw[2] = static_cast<uint8_t>(seq & 0xFFU);
  raw[3] = static_cast<uint8_t>(seq >> 8U);
  for (size_t i = 0; i < len; ++i) {
    raw[kHeaderSize + i] = payload[i];
  }
  const size_t body = kHeaderSize + len;
  const uint16_t crc = crc16(raw, body);
  raw[body] = static_cast<uint8_t>(crc & 0xFFU);
  raw[body + 1U] = static_cast<uint8_t>(crc >> 8U);
  const size_t total = body + kCrcSize;
  if (cap < 1U) {
    return 0;
  }
  const size_t n = cobs_encode(raw, total, out, cap - 1U);
  if (n == 0U) {
    return 0;
  }
  out[n] = 0U;
  return n + 1U;
}

}  // namespace proto
}  // namespace tilde
