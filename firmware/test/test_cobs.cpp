#include "check.hpp"
#include "golden.gen.hpp"
#include "protocol/cobs.hpp"
#include "test_util.hpp"

using namespace tilde::proto;

namespace {
// Big enough for the largest golden COBS vector (a 508-byte run).
constexpr size_t kBuf = 520;
uint8_t g_dec[kBuf];
uint8_t g_enc[kBuf];
uint8_t g_out[kBuf];
}  // namespace

TEST_CASE("cobs golden vectors encode and decode byte for byte") {
  for (const golden::CobsVector& v : golden::kCobs) {
    REQUIRE(v.decoded_len <= kBuf);
    REQUIRE(v.encoded_len <= kBuf);
    golden_copy(g_dec, v.decoded, v.decoded_len);
    golden_copy(g_enc, v.encoded, v.encoded_len);
    const size_t n = cobs_encode(g_dec, v.decoded_len, g_out, kBuf);
    CHECK_EQ(n, v.encoded_len);
    CHECK(test_util::equal(g_out, g_enc, v.encoded_len));
    CHECK_LE(n, cobs_max_encoded(v.decoded_len));
    size_t m = 9999;
    CHECK(cobs_decode(g_enc, v.encoded_len, g_out, kBuf, m));
    CHECK_EQ(m, v.decoded_len);
    CHECK(test_util::equal(g_out, g_dec, v.decoded_len));
  }
}

TEST_CASE("cobs encode refuses a buffer that may be too small") {
  uint8_t in[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  uint8_t out[10];
  CHECK_EQ(cobs_encode(in, sizeof in, out, sizeof out), 0U);
  CHECK_EQ(cobs_encode(in, sizeof in, g_out, 11), 11U);
}

TEST_CASE("cobs decode rejects malformed blocks") {
  size_t n = 0;
  const uint8_t truncated[] = {0x05, 0x11, 0x22};
  CHECK_FALSE(cobs_decode(truncated, sizeof truncated, g_out, kBuf, n));
  const uint8_t with_zero[] = {0x03, 0x11, 0x00};
  CHECK_FALSE(cobs_decode(with_zero, sizeof with_zero, g_out, kBuf, n));
  const uint8_t fits[] = {0x03, 0x11, 0x22};
  CHECK_FALSE(cobs_decode(fits, sizeof fits, g_out, 1, n));
  CHECK(cobs_decode(fits, sizeof fits, g_out, 2, n));
  CHECK_EQ(n, 2U);
}

TEST_CASE("cobs round-trips random data with zero runs") {
  test_util::Rng rng(99U);
  test_util::FirstFail encode, zero_free, decode, same;
  for (int round = 0; round < 40; ++round) {
    const size_t len = static_cast<size_t>(rng.next() % 400UL);
    for (size_t i = 0; i < len; ++i) {
      const uint8_t r = rng.byte();
      g_dec[i] = r < 64U ? 0U : r;
    }
    const size_t e = cobs_encode(g_dec, len, g_enc, kBuf);
    encode.note(e > 0U, round);
    for (size_t i = 0; i < e; ++i) {
      zero_free.note(g_enc[i] != 0U, round, static_cast<long>(i));
    }
    size_t d = 0;
    decode.note(cobs_decode(g_enc, e, g_out, kBuf, d) && d == len, round);
    same.note(test_util::equal(g_out, g_dec, len), round);
  }
  CHECK_EQ(encode.at, -1L);
  CHECK_EQ(zero_free.at, -1L);
  CHECK_EQ(decode.at, -1L);
  CHECK_EQ(same.at, -1L);
}
