// Framing: header + payload + CRC-16, COBS-encoded, 0x00-terminated.
// The streaming decoder owns one fixed buffer, never blocks, resynchronises at the
// next delimiter after garbage, and counts every kind of rejected frame.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/messages.gen.hpp"

namespace tilde {
namespace proto {

// Why a frame was rejected; the order matches the counters and the Python decoder.
enum class DecodeError : uint8_t {
  NONE = 0,
  SHORT,       // fewer bytes than header + CRC
  TOO_LONG,    // more than kMaxFrame decoded bytes: rejected whole
  COBS,        // malformed COBS (a code runs past the delimiter)
  CRC,
  VERSION,     // another protocol version
  UNKNOWN_ID,  // an id this schema does not define
  LENGTH,      // payload length does not match the id
};

struct DecodeCounters {
  uint32_t bytes;
  uint32_t frames;  // valid frames delivered
  uint32_t err_short;
  uint32_t err_too_long;
  uint32_t err_cobs;
  uint32_t err_crc;
  uint32_t err_version;
  uint32_t err_unknown_id;
  uint32_t err_length;

  uint32_t errors() const {
    return err_short + err_too_long + err_cobs + err_crc + err_version + err_unknown_id + err_length;
  }
};

// A decoded frame. `payload` points into the decoder's buffer and stays valid until
// the next call to feed().
struct FrameView {
  uint8_t version;
  uint8_t id;
  uint16_t seq;
  const uint8_t* payload;
  size_t len;
};

class StreamDecoder {
 public:
  StreamDecoder();

  // Consumes bytes until one valid frame is complete (got = true, `out` filled) or
  // the input runs out. Returns the number of bytes consumed; call again with the
  // rest. Never consumes past the delimiter of a delivered frame.
  size_t feed(const uint8_t* data, size_t n, FrameView& out, bool& got);

  const DecodeCounters& counters() const { return counters_; }
  DecodeError last_error() const { return last_error_; }
  void reset_counters();

 private:
  DecodeError finish(FrameView& out);
  void count(DecodeError e);

  uint8_t buf_[kMaxFrame];
  size_t len_;
  uint8_t code_left_;  // bytes left in the current COBS block
  bool zero_pending_;  // the current block ends in an implied zero
  bool discarding_;    // oversize: skip to the next delimiter
  bool in_frame_;      // at least one byte since the last delimiter
  DecodeError last_error_;
  DecodeCounters counters_;
};

// Encodes a frame with the given payload. Returns the bytes written (including the
// trailing 0x00), or 0 if the payload is too long or `cap` is too small.
size_t encode_frame(uint8_t id, uint16_t seq, const uint8_t* payload, size_t len, uint8_t* out, size_t cap);

// Worst-case size of an encoded frame with the delimiter, for sizing buffers.
constexpr size_t kMaxWireFrame = kMaxEncoded + 1U;

// Encodes a frame whose payload already sits at raw + kHeaderSize: writes the header
// into raw, then CRC and COBS in one pass into out, with the delimiter. Returns the
// bytes written, or 0 if the payload is too long or cap too small.
size_t encode_raw(uint8_t* raw, uint8_t id, uint16_t seq, size_t len, uint8_t* out, size_t cap);

template <typename M>
size_t encode_message(const M& m, uint16_t seq, uint8_t* out, size_t cap) {
  // Packed straight into the frame buffer: one copy fewer on the hot path.
  uint8_t raw[kHeaderSize + M::kPayloadSize + kCrcSize];
  pack(m, raw + kHeaderSize);
  return encode_raw(raw, M::kId, seq, M::kPayloadSize, out, cap);
}

}  // namespace proto
}  // namespace tilde
