// Cortex-M0 test image: the portable core + its unit tests under the tiny runner
// (firmware/test/check_runner.cpp), run bare-metal in qemu-system-arm -M microbit
// with semihosting. Output goes to QEMU's stdout; the exit status (0 = all checks
// passed, 1 = some failed, 3 = fault) becomes QEMU's exit code.
#include "check.hpp"
#include "m0_runtime.h"
#include "semihost.h"

namespace tilde_test {
void out_char(char c) { tilde_semihost_putc(c); }
}  // namespace tilde_test

int main() {
  tilde_test::out_str("tilde unit tests on an emulated Cortex-M0 (qemu microbit)\n");
  const int failures = tilde_test::run_all();
  // The stack is not guarded: running past the reserve would silently corrupt
  // .bss, so an overrun fails the run too.
  const uint32_t used = tilde_m0_stack_high_water();
  const uint32_t reserve = tilde_m0_stack_reserve();
  tilde_test::out_str("stack: ");
  tilde_test::out_uint(used);
  tilde_test::out_str(" of ");
  tilde_test::out_uint(reserve);
  tilde_test::out_str(" bytes used\n");
  if (used > reserve) {
    tilde_test::out_str("FAIL stack overran its reserve\n");
    return 1;
  }
  // Not the raw count: exit statuses wrap at 256.
  return failures == 0 ? 0 : 1;
}
