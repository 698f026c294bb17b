// Instruction-count benchmarks on the emulated Cortex-M0 (qemu -M microbit).
//
// A region is a function `void fn(void* ctx)`. tilde_bench::run(name, fn, ctx)
// calls it once between two marker functions, tilde_bench_begin() and
// tilde_bench_end(), then prints "BENCH_REGION <name>" over semihosting.
// tools/m0_count.py loads a QEMU TCG plugin (tools/m0_insn_window.c) that counts
// the instructions executed from the entry of tilde_bench_begin to the entry of
// tilde_bench_end, once per region, in order; the k-th count belongs to the
// k-th BENCH_REGION line.
//
// The harness always runs an empty region first ("__empty", a bare `bx lr`), and
// the script subtracts its count from every other region. So the reported count
// is: every instruction the region function and its callees execute, from its
// first instruction up to (not including) its final return instruction. An
// empty region counts 0; the call into the region, the markers and the harness
// count nothing. The harness code between the markers is the same for every
// region (one noipa function), so the subtraction is exact.
//
// Rules for regions: do set-up (building inputs, constructing objects) outside
// the region, keep results reachable (write them into ctx), check them after
// run() returns, and use region names without spaces. Interrupts are off.
#pragma once

namespace tilde_bench {

using RegionFn = void (*)(void* ctx);

// Runs fn(ctx) once between the markers and reports `name`.
void run(const char* name, RegionFn fn, void* ctx);

// Prints a line to the semihosting console (outside any region).
void print(const char* s);

// Marks the image as failed (a region's result was wrong); the run exits 1.
void fail(const char* what);

}  // namespace tilde_bench

// Defined by bench_main.cpp: runs every region. Called once from the harness's
// main() after the calibration region.
void tilde_bench_regions();
