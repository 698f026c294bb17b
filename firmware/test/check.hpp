// One test API for every target. Natively the tests run under doctest; on the
// emulated AVR and Cortex-M0 (no exceptions, no iostream) a tiny runner with the
// same macro names takes its place, so the same test sources run everywhere.
#pragma once

#if defined(TILDE_TEST_DOCTEST)
#if __has_include(<doctest/doctest.h>)
#include <doctest/doctest.h>  // Debian's doctest-dev
#else
#include <doctest.h>  // PlatformIO's doctest/doctest library
#endif
#else

namespace tilde_test {

using TestFn = void (*)();

struct Case {
  const char* name;
  TestFn fn;
  Case* next;
};

// Links a case into the registry; called from static initialisers.
bool add(Case* c);
// Records a failed check; the runner reports it with the case name.
void fail(const char* file, int line, const char* expr);
// Runs every registered case and returns the number of failed checks.
int run_all();

// Board hooks, implemented once per target (UART, semihosting, stdout).
void out_char(char c);
void out_str(const char* s);
void out_uint(unsigned long v);

}  // namespace tilde_test

#define TT_CAT2(a, b) a##b
#define TT_CAT(a, b) TT_CAT2(a, b)
#define TT_CASE_IMPL(name, fn, reg)                                   \
  static void fn();                                                   \
  static ::tilde_test::Case TT_CAT(fn, _case) = {name, &fn, nullptr}; \
  static const bool reg = ::tilde_test::add(&TT_CAT(fn, _case));      \
  static void fn()
#define TEST_CASE(name) TT_CASE_IMPL(name, TT_CAT(tt_case_fn_, __LINE__), TT_CAT(tt_case_reg_, __LINE__))

#define CHECK(expr) ((expr) ? (void)0 : ::tilde_test::fail(__FILE__, __LINE__, #expr))
#define CHECK_FALSE(expr) CHECK(!(expr))
#define CHECK_EQ(a, b) CHECK((a) == (b))
#define CHECK_NE(a, b) CHECK((a) != (b))
#define CHECK_LE(a, b) CHECK((a) <= (b))
#define CHECK_GE(a, b) CHECK((a) >= (b))
#define CHECK_LT(a, b) CHECK((a) < (b))
#define CHECK_GT(a, b) CHECK((a) > (b))
// REQUIRE stops the current case; use it only at test-case level, not in helpers.
#define REQUIRE(expr)                                   \
  do {                                                  \
    if (!(expr)) {                                      \
      ::tilde_test::fail(__FILE__, __LINE__, #expr);    \
      return;                                           \
    }                                                   \
  } while (0)
#define REQUIRE_EQ(a, b) REQUIRE((a) == (b))

#endif
