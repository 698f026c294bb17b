// TEMPORARY bring-up test (delete once firmware/test/test_*.cpp exist).
#include <stdint.h>
#include "check.hpp"
static uint16_t crc16_ccitt(const uint8_t* p, uint16_t n) {
  uint16_t crc = 0xFFFF;
  while (n-- > 0) {
    crc = static_cast<uint16_t>(crc ^ static_cast<uint16_t>(*p++ << 8));
    for (uint8_t i = 0; i < 8; ++i) {
      crc = (crc & 0x8000U) ? static_cast<uint16_t>((crc << 1) ^ 0x1021U) : static_cast<uint16_t>(crc << 1);
    }
  }
  return crc;
}
TEST_CASE("selftest crc16 ccitt-false") {
  const uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK_EQ(crc16_ccitt(msg, 9), 0x29B1U);
}
TEST_CASE("selftest arithmetic") {
  volatile int32_t a = 100000;
  CHECK_EQ(a * 3, 300000);
  volatile float f = 1.5f;
  CHECK(f * 2.0f == 3.0f);
}
