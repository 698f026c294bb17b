#!/usr/bin/env bash
# Build the ATmega2560 test image and run it in simavr; exit status = result.
#
#   tools/run_avr_tests.sh [--timeout-s S]        build/avr: all AVR images
#                                                 (test image + TeleHand sketch),
#                                                 then run the tests: 0 = pass
#   tools/run_avr_tests.sh --expect-fail [...]    build/avr-fail with
#                                                 TILDE_FORCE_FAIL=ON; succeeds only
#                                                 if the forced CHECK fails the run
#
# The simavr runner (firmware/sim/avr_test_runner) comes from the native tree in
# build/native; if that tree cannot be configured yet, firmware/sim is built on
# its own in build/sim. Runner exit status: 0 pass, 1 failed checks, 2 crash,
# timeout or load error.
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
    *) echo "run_avr_tests.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done

log() { printf '== %s\n' "$*" >&2; }

# configure <build dir> <source dir> [cmake args...]: the toolchain file can only be
# given on a fresh tree; later runs just re-configure (this picks up new sources).
configure() {
  local dir="$1" src="$2"; shift 2
  if [[ -f "$dir/CMakeCache.txt" ]]; then
    local args=() a
    for a in "$@"; do [[ "$a" == -DCMAKE_TOOLCHAIN_FILE=* ]] || args+=("$a"); done
    cmake -S "$src" -B "$dir" "${args[@]}" >/dev/null
  else
    cmake -S "$src" -B "$dir" -G Ninja "$@" >/dev/null
  fi
}

# 1. The AVR image(s).
if [[ $expect_fail -eq 1 ]]; then
  avr_dir=build/avr-fail
  avr_targets=(tilde_tests_avr)
  force=ON
else
  avr_dir=build/avr
  avr_targets=()  # everything: test image and TeleHand
  force=OFF
fi
log "AVR build in $avr_dir (TILDE_FORCE_FAIL=$force)"
configure "$avr_dir" . -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake -DTILDE_FORCE_FAIL=$force
ninja -C "$avr_dir" "${avr_targets[@]}"
elf="$avr_dir/firmware/test/targets/avr/tilde_tests_avr.elf"

# 2. The native simavr runner.
runner=""
if configure build/native . 2>build/native-configure.log; then
  ninja -C build/native avr_test_runner
  runner=build/native/firmware/sim/avr_test_runner
else
  log "native tree does not configure yet (see build/native-configure.log); building firmware/sim alone in build/sim"
  configure build/sim firmware/sim
  ninja -C build/sim avr_test_runner
  runner=build/sim/avr_test_runner
fi

# 3. Run.
log "simavr: $runner --timeout-s $timeout_s $elf"
out="$avr_dir/tilde_tests_avr.out"
set +e
"$runner" --timeout-s "$timeout_s" "$elf" | tee "$out"
rc=${PIPESTATUS[0]}
set -e

if [[ $expect_fail -eq 0 ]]; then
  if [[ $rc -eq 0 ]]; then log "AVR tests passed"; else log "AVR tests FAILED (runner exit $rc)"; fi
  exit "$rc"
fi

# Self-check: the run must fail because of the forced CHECK, not crash or time out.
if [[ $rc -eq 1 ]] && grep -q '^FAIL forced failure at ' "$out"; then
  log "expect-fail OK: the forced failure failed the run (runner exit $rc)"
  exit 0
fi
log "expect-fail BROKEN: runner exit $rc, forced failure line $(grep -c '^FAIL forced failure' "$out" || true) times"
exit 1
