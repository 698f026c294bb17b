// libFuzzer harness for the streaming frame decoder.
//
// Built by tools/run_fuzz.sh with clang++ -fsanitize=fuzzer,address,undefined. Each
// input is fed to a StreamDecoder in chunks whose sizes are derived from the input
// itself (a hash of it seeds a small PRNG), so the decoder's state has to survive
// arbitrary splits. The harness aborts when:
//   - a delivered frame does not unpack, re-pack to the same payload bytes, or
//     re-encode to a frame that decodes (alone, in one feed) to identical values;
//   - feed() consumes past a delivered frame's delimiter, or consumes nothing;
//   - the counters disagree with the input: bytes != bytes fed, or frames + errors
//     != the number of non-empty delimited segments (so never more than the
//     delimiters seen);
//   - the streaming decoder disagrees with a block-wise reference built on
//     cobs_decode(): same frames in the same order, same count for every error kind.
// Also checks cobs_encode/cobs_decode round-trip the raw input.
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "protocol/cobs.hpp"
#include "protocol/crc16.hpp"
#include "protocol/frame.hpp"
#include "protocol/reflect.gen.hpp"

using namespace tilde::proto;

namespace {

// A valid frame takes at least 9 wire bytes, so this covers any input up to ~2 KiB.
constexpr size_t kMaxFramesTracked = 256;

#define FUZZ_CHECK(cond)                                                            \
  do {                                                                              \
    if (!(cond)) {                                                                  \
      fprintf(stderr, "fuzz_decoder: check failed at line %d: %s\n", __LINE__, #cond); \
      abort();                                                                      \
    }                                                                               \
  } while (0)

struct Frame {
  uint8_t id;
  uint16_t seq;
  size_t len;
  uint8_t payload[kMaxPayload];
};

struct Outcome {
  size_t n_frames;
  Frame frames[kMaxFramesTracked];
  uint32_t err[8];  // indexed by DecodeError
};

uint64_t hash_input(const uint8_t* data, size_t n) {
  uint64_t h = 0xCBF29CE484222325ULL;  // FNV-1a
  for (size_t i = 0; i < n; ++i) {
    h ^= data[i];
    h *= 0x100000001B3ULL;
  }
  return h;
}

uint64_t next_rand(uint64_t& s) {  // xorshift64*
  s ^= s >> 12U;
  s ^= s << 25U;
  s ^= s >> 27U;
  return s * 0x2545F4914F6CDD1DULL;
}

size_t next_chunk(uint64_t& s, size_t left) {
  const uint64_t r = next_rand(s);
  size_t c = 0;
  switch (r & 3U) {
    case 0: c = 1; break;                                        // byte at a time
    case 1: c = 1U + static_cast<size_t>((r >> 8U) % 8U); break;  // small
    case 2: c = 1U + static_cast<size_t>((r >> 8U) % 160U); break;  // around a frame
    default: c = left; break;                                    // the rest
  }
  return c < left ? c : left;
}

void record(Outcome& o, uint8_t id, uint16_t seq, const uint8_t* payload, size_t len) {
  FUZZ_CHECK(len <= kMaxPayload);
  if (o.n_frames < kMaxFramesTracked) {
    Frame& f = o.frames[o.n_frames];
    f.id = id;
    f.seq = seq;
    f.len = len;
    memcpy(f.payload, payload, len);
  }
  ++o.n_frames;
}

// Unpack, re-pack, re-encode and decode again: everything must come back identical.
void check_frame(const FrameView& f) {
  FUZZ_CHECK(f.version == kProtocolVersion);
  const int size = payload_size(f.id);
  FUZZ_CHECK(size >= 0 && static_cast<size_t>(size) == f.len);

  int64_t values[kMaxValues];
  const int count = reflect_unpack(f.id, f.payload, f.len, values);
  FUZZ_CHECK(count >= 0 && count == value_count(f.id));

  uint8_t payload[kMaxPayload];
  const int plen = reflect_pack(f.id, values, static_cast<size_t>(count), payload);
  FUZZ_CHECK(plen == size);
  FUZZ_CHECK(memcmp(payload, f.payload, f.len) == 0);

  uint8_t wire[kMaxWireFrame];
  const size_t w = encode_frame(f.id, f.seq, payload, static_cast<size_t>(plen), wire, sizeof(wire));
  FUZZ_CHECK(w > 1U && w <= kMaxWireFrame);
  FUZZ_CHECK(wire[w - 1U] == 0U);
  for (size_t i = 0; i + 1U < w; ++i) {
    FUZZ_CHECK(wire[i] != 0U);
  }

  StreamDecoder d;
  FrameView g;
  bool got = false;
  const size_t used = d.feed(wire, w, g, got);
  FUZZ_CHECK(got && used == w);
  FUZZ_CHECK(g.id == f.id && g.seq == f.seq && g.len == f.len);
  int64_t values2[kMaxValues];
  FUZZ_CHECK(reflect_unpack(g.id, g.payload, g.len, values2) == count);
  FUZZ_CHECK(memcmp(values, values2, static_cast<size_t>(count) * sizeof(int64_t)) == 0);
  const DecodeCounters& c = d.counters();
  FUZZ_CHECK(c.frames == 1U && c.errors() == 0U && c.bytes == w);
}

// Block-wise reference: classifies one non-empty segment (the bytes between two
// delimiters) the way frame.hpp documents, using cobs_decode() instead of the
// streaming state machine.
DecodeError reference_segment(const uint8_t* seg, size_t n, Outcome& o) {
  // Decoded size as far as the bytes go (a truncated last block counts what it has):
  // past kMaxFrame the frame is rejected whole, whatever follows.
  size_t decoded = 0;
  bool zero_pending = false;
  for (size_t i = 0; i < n;) {
    const size_t code = seg[i++];
    if (zero_pending) {
      ++decoded;
    }
    const size_t want = code - 1U;
    const size_t run = want < n - i ? want : n - i;
    decoded += run;
    i += run;
    zero_pending = code != 0xFFU;
  }
  if (decoded > kMaxFrame) {
    return DecodeError::TOO_LONG;
  }
  uint8_t raw[kMaxFrame];
  size_t len = 0;
  if (!cobs_decode(seg, n, raw, sizeof(raw), len)) {
    return DecodeError::COBS;
  }
  FUZZ_CHECK(len == decoded);
  if (len < kHeaderSize + kCrcSize) {
    return DecodeError::SHORT;
  }
  const size_t body = len - kCrcSize;
  if (crc16(raw, body) != static_cast<uint16_t>(raw[body] | (raw[body + 1U] << 8U))) {
    return DecodeError::CRC;
  }
  if (raw[0] != kProtocolVersion) {
    return DecodeError::VERSION;
  }
  const int size = payload_size(raw[1]);
  if (size < 0) {
    return DecodeError::UNKNOWN_ID;
  }
  if (static_cast<size_t>(size) != body - kHeaderSize) {
    return DecodeError::LENGTH;
  }
  record(o, raw[1], static_cast<uint16_t>(raw[2] | (raw[3] << 8U)), raw + kHeaderSize, body - kHeaderSize);
  return DecodeError::NONE;
}

void reference_decode(const uint8_t* data, size_t n, Outcome& o) {
  size_t start = 0;
  for (size_t i = 0; i < n; ++i) {
    if (data[i] != 0U) {
      continue;
    }
    if (i > start) {
      const DecodeError e = reference_segment(data + start, i - start, o);
      if (e != DecodeError::NONE) {
        ++o.err[static_cast<size_t>(e)];
      }
    }
    start = i + 1U;
  }
}

void check_cobs_roundtrip(const uint8_t* data, size_t n) {
  uint8_t enc[cobs_max_encoded(512U)];
  uint8_t dec[512];
  if (n > 512U) {
    n = 512U;
  }
  const size_t e = cobs_encode(data, n, enc, sizeof(enc));
  FUZZ_CHECK(e > 0U && e <= cobs_max_encoded(n));
  for (size_t i = 0; i < e; ++i) {
    FUZZ_CHECK(enc[i] != 0U);
  }
  size_t d = 0;
  FUZZ_CHECK(cobs_decode(enc, e, dec, sizeof(dec), d));
  FUZZ_CHECK(d == n && memcmp(dec, data, n) == 0);
  // Too small a buffer is refused, never overrun.
  if (e > 0U) {
    FUZZ_CHECK(cobs_encode(data, n, enc, cobs_max_encoded(n) - 1U) == 0U);
  }
}

Outcome g_stream;
Outcome g_reference;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  g_stream.n_frames = 0;
  g_reference.n_frames = 0;
  memset(g_stream.err, 0, sizeof(g_stream.err));
  memset(g_reference.err, 0, sizeof(g_reference.err));

  StreamDecoder d;
  uint64_t rng = hash_input(data, size) | 1U;
  size_t fed = 0;
  size_t delimiters = 0;  // all 0x00 bytes consumed
  size_t segments = 0;    // delimiters that end at least one byte
  bool in_segment = false;
  uint32_t last_frames = 0;
  uint32_t last_errors = 0;

  while (fed < size) {
    const size_t chunk = next_chunk(rng, size - fed);
    size_t off = 0;
    while (off < chunk) {
      FrameView f;
      bool got = false;
      const size_t used = d.feed(data + fed + off, chunk - off, f, got);
      FUZZ_CHECK(used > 0U && used <= chunk - off);
      for (size_t i = 0; i < used; ++i) {
        if (data[fed + off + i] == 0U) {
          ++delimiters;
          if (in_segment) {
            ++segments;
          }
          in_segment = false;
        } else {
          in_segment = true;
        }
      }
      const DecodeCounters& c = d.counters();
      if (got) {
        // Never past the delimiter of a delivered frame.
        FUZZ_CHECK(data[fed + off + used - 1U] == 0U);
        FUZZ_CHECK(d.last_error() == DecodeError::NONE);
        FUZZ_CHECK(c.frames == last_frames + 1U);
        record(g_stream, f.id, f.seq, f.payload, f.len);
        check_frame(f);
      } else {
        FUZZ_CHECK(c.frames == last_frames);
        FUZZ_CHECK(off + used == chunk);
      }
      FUZZ_CHECK(c.errors() >= last_errors);
      if (c.errors() > last_errors) {
        FUZZ_CHECK(d.last_error() != DecodeError::NONE || got);
      }
      last_frames = c.frames;
      last_errors = c.errors();
      FUZZ_CHECK(c.bytes == fed + off + used);
      FUZZ_CHECK(static_cast<size_t>(c.frames) + c.errors() == segments);
      FUZZ_CHECK(segments <= delimiters);
      off += used;
    }
    fed += chunk;
  }

  const DecodeCounters& c = d.counters();
  FUZZ_CHECK(c.bytes == size);
  FUZZ_CHECK(c.frames == g_stream.n_frames);

  reference_decode(data, size, g_reference);
  FUZZ_CHECK(g_reference.n_frames == g_stream.n_frames);
  const size_t tracked = g_stream.n_frames < kMaxFramesTracked ? g_stream.n_frames : kMaxFramesTracked;
  for (size_t i = 0; i < tracked; ++i) {
    const Frame& a = g_stream.frames[i];
    const Frame& b = g_reference.frames[i];
    FUZZ_CHECK(a.id == b.id && a.seq == b.seq && a.len == b.len);
    FUZZ_CHECK(memcmp(a.payload, b.payload, a.len) == 0);
  }
  FUZZ_CHECK(c.err_short == g_reference.err[static_cast<size_t>(DecodeError::SHORT)]);
  FUZZ_CHECK(c.err_too_long == g_reference.err[static_cast<size_t>(DecodeError::TOO_LONG)]);
  FUZZ_CHECK(c.err_cobs == g_reference.err[static_cast<size_t>(DecodeError::COBS)]);
  FUZZ_CHECK(c.err_crc == g_reference.err[static_cast<size_t>(DecodeError::CRC)]);
  FUZZ_CHECK(c.err_version == g_reference.err[static_cast<size_t>(DecodeError::VERSION)]);
  FUZZ_CHECK(c.err_unknown_id == g_reference.err[static_cast<size_t>(DecodeError::UNKNOWN_ID)]);
  FUZZ_CHECK(c.err_length == g_reference.err[static_cast<size_t>(DecodeError::LENGTH)]);

  check_cobs_roundtrip(data, size);
  return 0;
}
