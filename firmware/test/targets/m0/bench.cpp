// The benchmark harness: markers, the one measuring function, main(). See bench.hpp.
#include "bench.hpp"

#include "semihost.h"

// The markers. noipa: never inlined, cloned, merged or analysed across calls,
// so each keeps its own address and every call really happens. m0_count.py finds
// them by name with arm-none-eabi-nm; the plugin watches their entry addresses.
extern "C" __attribute__((noipa)) void tilde_bench_begin() { __asm__ volatile("" ::: "memory"); }
extern "C" __attribute__((noipa)) void tilde_bench_end() { __asm__ volatile("" ::: "memory"); }

namespace {

bool g_failed = false;

// The only code between the markers apart from the region itself; identical for
// every region, so the "__empty" calibration cancels it exactly.
__attribute__((noipa)) void measure(tilde_bench::RegionFn fn, void* ctx) {
  tilde_bench_begin();
  fn(ctx);
  tilde_bench_end();
}

__attribute__((noipa)) void empty_region(void* ctx) { (void)ctx; }

}  // namespace

// A loop of known length, checked by m0_count.py on every run: 1 (movs) +
// 100 x 2 (subs, bne) = 201 instructions before the return, which is not counted.
extern "C" void tilde_bench_known_loop(void* ctx);
__asm__(
    ".syntax unified\n"
    ".pushsection .text.tilde_bench_known_loop,\"ax\",%progbits\n"
    ".global tilde_bench_known_loop\n"
    ".type tilde_bench_known_loop, %function\n"
    ".thumb_func\n"
    ".balign 2\n"
    "tilde_bench_known_loop:\n"
    "  movs r0, #100\n"
    "1:\n"
    "  subs r0, #1\n"
    "  bne 1b\n"
    "  bx lr\n"
    ".size tilde_bench_known_loop, .-tilde_bench_known_loop\n"
    ".popsection\n"
    ".syntax divided\n");

namespace {

}  // namespace

namespace tilde_bench {

void print(const char* s) { tilde_semihost_puts(s); }

void run(const char* name, RegionFn fn, void* ctx) {
  measure(fn, ctx);
  tilde_semihost_puts("BENCH_REGION ");
  tilde_semihost_puts(name);
  tilde_semihost_puts("\n");
}

void fail(const char* what) {
  g_failed = true;
  tilde_semihost_puts("BENCH_FAIL ");
  tilde_semihost_puts(what);
  tilde_semihost_puts("\n");
}

}  // namespace tilde_bench

int main() {
  tilde_bench::run("__empty", empty_region, nullptr);
  tilde_bench::run("__known_loop_201", tilde_bench_known_loop, nullptr);
  tilde_bench_regions();
  tilde_semihost_puts(g_failed ? "BENCH_END failed\n" : "BENCH_END ok\n");
  return g_failed ? 1 : 0;
}
