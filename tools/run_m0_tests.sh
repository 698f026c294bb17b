#!/usr/bin/env bash
# Build the Cortex-M0 test image and run it bare-metal in QEMU; exit status = result.
#
#   tools/run_m0_tests.sh [--timeout-s S]        build/m0: both M0 images (tests +
#                                                bench), then run the tests: 0 = pass
#   tools/run_m0_tests.sh --expect-fail [...]    build/m0-fail with TILDE_FORCE_FAIL=ON;
#                                                succeeds only if the forced CHECK
#                                                fails the run
#
# The image runs in `qemu-system-arm -M microbit` (a Cortex-M0) with semihosting;
# QEMU's exit code is the program's: 0 pass, 1 failed checks, 3 fault. 124 means
# the timeout hit. QEMU 7.2 prints the semihosting console on stderr; the output
# is also kept in <build dir>/tilde_tests_m0.out.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

expect_fail=0
timeout_s=60
while [[ $# -gt 0 ]]; do
  case "$1" in
    --expect-fail) expect_fail=1; shift ;;
    --timeout-s) timeout_s="${2:?--timeout-s needs a value}"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "run_m0_tests.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done

log() { printf '== %s\n' "$*" >&2; }

# configure <build dir> [cmake args...]: the toolchain file can only be given on a
# fresh tree; later runs just re-configure (this picks up new sources).
configure() {
  local dir="$1"; shift
  if [[ -f "$dir/CMakeCache.txt" ]]; then
    local args=() a
    for a in "$@"; do [[ "$a" == -DCMAKE_TOOLCHAIN_FILE=* ]] || args+=("$a"); done
    cmake -S . -B "$dir" "${args[@]}" >/dev/null
  else
    cmake -S . -B "$dir" -G Ninja "$@" >/dev/null
  fi
}

if [[ $expect_fail -eq 1 ]]; then
  dir=build/m0-fail
  targets=(tilde_tests_m0)
  force=ON
else
  dir=build/m0
  targets=()  # everything: test image and bench image
  force=OFF
fi
log "M0 build in $dir (TILDE_FORCE_FAIL=$force)"
configure "$dir" -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake -DTILDE_FORCE_FAIL=$force
ninja -C "$dir" "${targets[@]}"
elf="$dir/firmware/test/targets/m0/tilde_tests_m0.elf"

qemu=(qemu-system-arm -M microbit -nographic -monitor none -serial none
      -semihosting-config enable=on,target=native -kernel "$elf")
log "qemu (timeout ${timeout_s}s): ${qemu[*]}"
out="$dir/tilde_tests_m0.out"
set +e
timeout --kill-after=5 "$timeout_s" "${qemu[@]}" </dev/null 2>&1 | tee "$out"
rc=${PIPESTATUS[0]}
set -e

if [[ $expect_fail -eq 0 ]]; then
  if [[ $rc -eq 0 ]] && grep -q '^test cases: [0-9]* passed, 0 failed$' "$out"; then
    log "M0 tests passed"
    exit 0
  fi
  if [[ $rc -eq 0 ]]; then
    log "M0 tests BROKEN: exit 0 but no clean 'test cases:' line"
    exit 1
  fi
  log "M0 tests FAILED (qemu exit $rc)"
  exit "$rc"
fi

# Self-check: the run must fail because of the forced CHECK, not crash or time out.
if [[ $rc -eq 1 ]] && grep -q '^FAIL forced failure at ' "$out"; then
  log "expect-fail OK: the forced failure failed the run (qemu exit $rc)"
  exit 0
fi
log "expect-fail BROKEN: qemu exit $rc, forced failure line $(grep -c '^FAIL forced failure' "$out" || true) times"
exit 1
