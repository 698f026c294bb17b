// TEMPORARY: exercises the M0 runner (static registration, .data copy, .bss
// zeroing) until firmware/test/test_*.cpp exist. Remove when they do.
#include <stdint.h>
#include <string.h>

#include "check.hpp"

namespace {
uint32_t g_data_word = 0x12345678u;  // .data: copied from flash by startup.c
uint32_t g_bss_words[8];             // .bss: zeroed by startup.c
struct Ctor {
  uint32_t v;
  Ctor() : v(g_data_word + 1u) {}
};
Ctor g_ctor;  // dynamic initialisation: needs .init_array to have run
}  // namespace

TEST_CASE("m0 selftest: data, bss, constructors") {
  CHECK_EQ(g_data_word, 0x12345678u);
  for (uint32_t w : g_bss_words) {
    CHECK_EQ(w, 0u);
  }
  CHECK_EQ(g_ctor.v, 0x12345679u);
}

TEST_CASE("m0 selftest: libc and arithmetic") {
  const char a[] = "tilde";
  char b[sizeof a];
  memcpy(b, a, sizeof a);
  CHECK_EQ(strcmp(a, b), 0);
  volatile uint32_t x = 100000u;
  volatile uint32_t y = 7u;
  CHECK_EQ(x / y, 14285u);  // software division (__aeabi_uidiv) on ARMv6-M
  CHECK_EQ(static_cast<uint64_t>(x) * x, 10000000000ull);
}
