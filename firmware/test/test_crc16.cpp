#include "check.hpp"
#include "protocol/crc16.hpp"
#include "test_util.hpp"

using namespace tilde::proto;

TEST_CASE("crc16 check value on 123456789 is 0x29B1 (CRC-16/CCITT-FALSE)") {
  const uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK_EQ(crc16(msg, sizeof msg), kCrc16Check);
  CHECK_EQ(crc16_update_table(kCrc16Init, msg, sizeof msg), 0x29B1U);
  CHECK_EQ(crc16_update_compact(kCrc16Init, msg, sizeof msg), 0x29B1U);
}

TEST_CASE("crc16 table and compact forms agree and update incrementally") {
  test_util::Rng rng(7U);
  uint8_t buf[64];
  for (int round = 0; round < 50; ++round) {
    const size_t n = static_cast<size_t>(rng.next() % sizeof buf);
    for (size_t i = 0; i < n; ++i) {
      buf[i] = rng.byte();
    }
    const uint16_t a = crc16_update_table(kCrc16Init, buf, n);
    CHECK_EQ(a, crc16_update_compact(kCrc16Init, buf, n));
    const size_t cut = n / 2U;
    CHECK_EQ(a, crc16_update(crc16_update(kCrc16Init, buf, cut), buf + cut, n - cut));
  }
}

TEST_CASE("crc16 of nothing is the init value") { CHECK_EQ(crc16(nullptr, 0), 0xFFFFU); }
