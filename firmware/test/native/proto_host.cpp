// C ABI over the portable protocol code, loaded by the Python tests with ctypes so
// that every message crosses languages in both directions.
#include <stddef.h>
#include <stdint.h>

#include "protocol/frame.hpp"
#include "protocol/reflect.gen.hpp"

using namespace tilde::proto;

extern "C" {

uint32_t tilde_schema_hash(void) { return kSchemaHash; }
uint32_t tilde_max_values(void) { return static_cast<uint32_t>(kMaxValues); }

// Packs flat values and frames them. Returns the wire length, or -1.
int tilde_encode(uint8_t id, uint16_t seq, const int64_t* values, size_t n, uint8_t* out, size_t cap) {
  uint8_t payload[kMaxPayload];
  const int len = reflect_pack(id, values, n, payload);
  if (len < 0) {
    return -1;
  }
  const size_t w = encode_frame(id, seq, payload, static_cast<size_t>(len), out, cap);
  return w == 0U ? -1 : static_cast<int>(w);
}

void* tilde_decoder_new(void) { return new StreamDecoder(); }
void tilde_decoder_free(void* d) { delete static_cast<StreamDecoder*>(d); }

// Feeds bytes; for each valid frame writes id, seq, value count and kMaxValues
// values (fixed stride). Returns the number of frames written (at most max_frames;
// later frames are decoded and counted but not written).
int tilde_decoder_feed(void* handle, const uint8_t* data, size_t n, uint8_t* ids, uint16_t* seqs, int32_t* counts,
                       int64_t* values, size_t max_frames) {
  StreamDecoder& d = *static_cast<StreamDecoder*>(handle);
  size_t frames = 0;
  size_t off = 0;
  while (off < n) {
    FrameView f;
    bool got = false;
    off += d.feed(data + off, n - off, f, got);
    if (got && frames < max_frames) {
      ids[frames] = f.id;
      seqs[frames] = f.seq;
      counts[frames] = reflect_unpack(f.id, f.payload, f.len, values + frames * kMaxValues);
      ++frames;
    }
  }
  return static_cast<int>(frames);
}

// bytes, frames, short, too_long, cobs, crc, version, unknown_id, length
void tilde_decoder_counters(void* handle, uint32_t* out) {
  const DecodeCounters& c = static_cast<StreamDecoder*>(handle)->counters();
  out[0] = c.bytes;
  out[1] = c.frames;
  out[2] = c.err_short;
  out[3] = c.err_too_long;
  out[4] = c.err_cobs;
  out[5] = c.err_crc;
  out[6] = c.err_version;
  out[7] = c.err_unknown_id;
  out[8] = c.err_length;
}

}  // extern "C"
