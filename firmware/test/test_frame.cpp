#include "check.hpp"
#include "golden.gen.hpp"
#include "protocol/cobs.hpp"
#include "protocol/crc16.hpp"
#include "protocol/frame.hpp"
#include "test_util.hpp"

using namespace tilde::proto;

namespace {

uint8_t g_wire[700];
uint8_t g_stream[1400];

SetTargets make_targets(int16_t base) {
  SetTargets m;
  for (size_t i = 0; i < kJoints; ++i) {
    m.target_um[i] = static_cast<int16_t>(base + static_cast<int16_t>(i) * 100);
  }
  return m;
}

// Feeds everything, collecting up to max frames; returns how many arrived.
size_t feed_all(StreamDecoder& d, const uint8_t* data, size_t n, uint8_t* ids, uint16_t* seqs, size_t max) {
  size_t got_n = 0;
  size_t off = 0;
  while (off < n) {
    FrameView f;
    bool got = false;
    off += d.feed(data + off, n - off, f, got);
    if (got && got_n < max) {
      ids[got_n] = f.id;
      seqs[got_n] = f.seq;
      ++got_n;
    }
  }
  return got_n;
}

}  // namespace

TEST_CASE("frame encode then decode returns the message, seq and payload") {
  const SetTargets m = make_targets(1500);
  uint8_t wire[kMaxWireFrame];
  const size_t n = encode_message(m, 0xBEEF, wire, sizeof wire);
  REQUIRE(n > 0U);
  CHECK_EQ(wire[n - 1U], 0U);
  for (size_t i = 0; i + 1U < n; ++i) {
    CHECK_NE(wire[i], 0U);
  }
  StreamDecoder d;
  FrameView f;
  bool got = false;
  CHECK_EQ(d.feed(wire, n, f, got), n);
  REQUIRE(got);
  CHECK_EQ(f.version, kProtocolVersion);
  CHECK_EQ(f.id, SetTargets::kId);
  CHECK_EQ(f.seq, 0xBEEFU);
  SetTargets back;
  REQUIRE(unpack(f.payload, f.len, back));
  for (size_t i = 0; i < kJoints; ++i) {
    CHECK_EQ(back.target_um[i], m.target_um[i]);
  }
  CHECK_EQ(d.counters().frames, 1U);
  CHECK_EQ(d.counters().errors(), 0U);
  CHECK_EQ(d.counters().bytes, static_cast<uint32_t>(n));
}

TEST_CASE("frame decoder stops at a delivered frame and resumes with the rest") {
  size_t n = 0;
  for (uint16_t s = 0; s < 5U; ++s) {
    n += encode_message(make_targets(static_cast<int16_t>(s)), s, g_stream + n, sizeof g_stream - n);
  }
  StreamDecoder d;
  uint8_t ids[8];
  uint16_t seqs[8];
  CHECK_EQ(feed_all(d, g_stream, n, ids, seqs, 8), 5U);
  for (uint16_t s = 0; s < 5U; ++s) {
    CHECK_EQ(seqs[s], s);
  }
}

TEST_CASE("frame decoder gives the same result byte by byte") {
  size_t n = encode_message(make_targets(300), 7, g_stream, sizeof g_stream);
  n += encode_message(make_targets(900), 8, g_stream + n, sizeof g_stream - n);
  StreamDecoder d;
  size_t frames = 0;
  for (size_t i = 0; i < n; ++i) {
    FrameView f;
    bool got = false;
    CHECK_EQ(d.feed(g_stream + i, 1, f, got), 1U);
    if (got) {
      ++frames;
      CHECK_EQ(f.seq, static_cast<uint16_t>(6U + frames));
    }
  }
  CHECK_EQ(frames, 2U);
}

TEST_CASE("frame decoder resyncs at the next delimiter after garbage") {
  test_util::Rng rng(5U);
  size_t n = 0;
  for (int i = 0; i < 300; ++i) {
    g_stream[n++] = static_cast<uint8_t>(rng.byte() | 1U);  // garbage with no delimiter
  }
  g_stream[n++] = 0U;
  n += encode_message(make_targets(4000), 77, g_stream + n, sizeof g_stream - n);
  StreamDecoder d;
  uint8_t ids[4];
  uint16_t seqs[4];
  CHECK_EQ(feed_all(d, g_stream, n, ids, seqs, 4), 1U);
  CHECK_EQ(seqs[0], 77U);
  CHECK_EQ(d.counters().err_too_long, 1U);
  CHECK_EQ(d.counters().errors(), 1U);
}

TEST_CASE("frame decoder ignores empty frames and counts each rejection kind") {
  StreamDecoder d;
  const uint8_t zeros[] = {0, 0, 0, 0};
  FrameView f;
  bool got = true;
  CHECK_EQ(d.feed(zeros, sizeof zeros, f, got), sizeof zeros);
  CHECK_FALSE(got);
  CHECK_EQ(d.counters().errors(), 0U);
  for (const golden::RejectVector& r : golden::kRejects) {
    REQUIRE(r.wire_len <= sizeof g_wire);
    golden_copy(g_wire, r.wire, r.wire_len);
    StreamDecoder one;
    CHECK_EQ(one.feed(g_wire, r.wire_len, f, got), r.wire_len);
    CHECK_FALSE(got);
    CHECK(one.last_error() == r.error);
    CHECK_EQ(one.counters().errors(), 1U);
    // The same garbage followed by a good frame still yields the good frame.
    const size_t m = encode_message(make_targets(2000), 5, g_wire, sizeof g_wire);
    CHECK_EQ(one.feed(g_wire, m, f, got), m);
    CHECK(got);
  }
}

TEST_CASE("frame decoder rejects an oversize frame whole, never truncated") {
  // A valid frame one byte longer than kMaxFrame: header + kMaxPayload + 1 + CRC.
  uint8_t raw[kMaxFrame + 1U];
  raw[0] = kProtocolVersion;
  raw[1] = SetTargets::kId;
  raw[2] = 0;
  raw[3] = 0;
  for (size_t i = 4; i < kMaxFrame - 1U; ++i) {
    raw[i] = static_cast<uint8_t>(i);
  }
  const uint16_t crc = crc16(raw, kMaxFrame - 1U);
  raw[kMaxFrame - 1U] = static_cast<uint8_t>(crc & 0xFFU);
  raw[kMaxFrame] = static_cast<uint8_t>(crc >> 8U);
  size_t n = cobs_encode(raw, sizeof raw, g_wire, sizeof g_wire - 1U);
  REQUIRE(n > 0U);
  g_wire[n++] = 0U;
  StreamDecoder d;
  FrameView f;
  bool got = false;
  d.feed(g_wire, n, f, got);
  CHECK_FALSE(got);
  CHECK_EQ(d.counters().err_too_long, 1U);
  CHECK_EQ(d.counters().errors(), 1U);
}

TEST_CASE("frame encode refuses oversize payloads and small buffers") {
  uint8_t payload[kMaxPayload + 1U] = {};
  uint8_t out[kMaxWireFrame];
  CHECK_EQ(encode_frame(0x10, 0, payload, kMaxPayload + 1U, out, sizeof out), 0U);
  CHECK_GT(encode_frame(0x10, 0, payload, kMaxPayload, out, sizeof out), 0U);
  CHECK_EQ(encode_frame(0x10, 0, payload, 24, out, 10), 0U);
}

TEST_CASE("frame decoder never accepts a frame with one flipped bit") {
  uint8_t wire[kMaxWireFrame];
  const size_t n = encode_message(make_targets(1234), 3, wire, sizeof wire);
  unsigned accepted = 0;
  for (size_t byte = 0; byte + 1U < n; ++byte) {
    for (unsigned bit = 0; bit < 8U; ++bit) {
      uint8_t copy[kMaxWireFrame];
      for (size_t i = 0; i < n; ++i) {
        copy[i] = wire[i];
      }
      copy[byte] = static_cast<uint8_t>(copy[byte] ^ (1U << bit));
      StreamDecoder d;
      size_t off = 0;
      while (off < n) {
        FrameView f;
        bool got = false;
        off += d.feed(copy + off, n - off, f, got);
        if (got) {
          ++accepted;
        }
      }
    }
  }
  CHECK_EQ(accepted, 0U);
}
