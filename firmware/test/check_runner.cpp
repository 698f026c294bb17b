// The tiny runner used on emulated targets. It prints one line per failure and a
// closing "N passed, N failed" line that CI reads; the board's main turns the
// result into an exit status.
#include "check.hpp"

#if !defined(TILDE_TEST_DOCTEST)

namespace tilde_test {
namespace {
Case* g_head = nullptr;
Case* g_tail = nullptr;
const char* g_current = "";
int g_failures = 0;
}  // namespace

bool add(Case* c) {
  // Append, so cases run in definition order within a file.
  if (g_tail == nullptr) {
    g_head = c;
  } else {
    g_tail->next = c;
  }
  g_tail = c;
  return true;
}

void fail(const char* file, int line, const char* expr) {
  ++g_failures;
  out_str("FAIL ");
  out_str(g_current);
  out_str(" at ");
  out_str(file);
  out_char(':');
  out_uint(static_cast<unsigned long>(line));
  out_str(": ");
  out_str(expr);
  out_char('\n');
}

void out_str(const char* s) {
  while (*s != '\0') {
    out_char(*s++);
  }
}

void out_uint(unsigned long v) {
  char buf[12];
  int n = 0;
  do {
    buf[n++] = static_cast<char>('0' + (v % 10UL));
    v /= 10UL;
  } while (v != 0UL && n < 11);
  while (n > 0) {
    out_char(buf[--n]);
  }
}

int run_all() {
  unsigned long passed = 0;
  unsigned long failed = 0;
  for (Case* c = g_head; c != nullptr; c = c->next) {
    g_current = c->name;
    const int before = g_failures;
    c->fn();
    if (g_failures == before) {
      ++passed;
    } else {
      ++failed;
    }
  }
  out_str("test cases: ");
  out_uint(passed);
  out_str(" passed, ");
  out_uint(failed);
  out_str(" failed\n");
  return g_failures;
}

}  // namespace tilde_test

#endif
