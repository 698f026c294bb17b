#include "check.hpp"
#include "golden.gen.hpp"
#include "protocol/frame.hpp"
#include "protocol/reflect.gen.hpp"
#include "test_util.hpp"

using namespace tilde::proto;

namespace {
uint8_t g_wire[kMaxWireFrame];
uint8_t g_out[kMaxWireFrame];
int64_t g_expect[kMaxValues];
int64_t g_got[kMaxValues];
}  // namespace

TEST_CASE("golden: schema hash and CRC check value match this build") {
  CHECK_EQ(golden::kSchemaHash, kSchemaHash);
  CHECK_EQ(golden::kCrcCheck, 0x29B1U);
}

TEST_CASE("golden: every frame decodes to its fields and encodes to its bytes") {
  for (const golden::FrameVector& v : golden::kFrames) {
    REQUIRE(v.wire_len <= sizeof g_wire);
    REQUIRE(v.n_values <= kMaxValues);
    golden_copy(g_wire, v.wire, v.wire_len);
    golden_copy(g_expect, v.values, v.n_values * sizeof(int64_t));
    StreamDecoder d;
    FrameView f;
    bool got = false;
    CHECK_EQ(d.feed(g_wire, v.wire_len, f, got), v.wire_len);
    REQUIRE(got);
    CHECK_EQ(f.id, v.id);
    CHECK_EQ(f.seq, v.seq);
    const int n = reflect_unpack(f.id, f.payload, f.len, g_got);
    REQUIRE(n == static_cast<int>(v.n_values));
    test_util::FirstFail values;
    for (size_t i = 0; i < v.n_values; ++i) {
      values.note(g_got[i] == g_expect[i], static_cast<long>(v.id), static_cast<long>(i));
    }
    CHECK_EQ(values.item, -1L);  // the first field value that differs
    uint8_t payload[kMaxPayload];
    const int len = reflect_pack(v.id, g_expect, v.n_values, payload);
    REQUIRE(len >= 0);
    const size_t w = encode_frame(v.id, v.seq, payload, static_cast<size_t>(len), g_out, sizeof g_out);
    CHECK_EQ(w, v.wire_len);
    CHECK(test_util::equal(g_out, g_wire, v.wire_len));
  }
}
