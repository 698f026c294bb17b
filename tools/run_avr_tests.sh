#!/usr/bin/env bash
# Build the ATmega2560 test image(s) and run them in simavr; exit status = result.
#
#   tools/run_avr_tests.sh [--split] [--timeout-s S]
#       build/avr: every AVR image (tests + TeleHand sketch), then run the
#       tests in simavr: exit 0 only if every image passes.
#       --split: one image per test file (TILDE_AVR_SPLIT_TESTS=ON), for when all
#       tests together do not fit the 8 KB of SRAM.
#   tools/run_avr_tests.sh --expect-fail [--split] [--timeout-s S]
#       build/avr-fail with TILDE_FORCE_FAIL=ON; succeeds only if every image
#       fails the run through the forced CHECK (exit 1), not a crash or timeout.
#
# The simavr runner (firmware/sim/avr_test_runner) comes from the native tree in
# build/native; if that tree cannot be configured, firmware/sim is built on its
# own in build/sim. Runner exit status: 0 pass, 1 failed checks, 2 crash,
# timeout or load error; the script exits with the worst of them.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

expect_fail=0
split=OFF
timeout_s=60
while [[ $# -gt 0 ]]; do
  case "$1" in
    --expect-fail) expect_fail=1; shift ;;
    --split) split=ON; shift ;;
    --timeout-s) timeout_s="${2:?--timeout-s needs a value}"; shift 2 ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "run_avr_tests.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done

log() { printf '== %s\n' "$*" >&2; }

# configure <build dir> <source dir> [cmake args...]: the toolchain file is only
# given to a fresh tree; later runs re-configure (and so pick up new sources).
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

# 1. The AVR images.
if [[ $expect_fail -eq 1 ]]; then
  avr_dir=build/avr-fail; force=ON
else
  avr_dir=build/avr; force=OFF
fi
log "AVR build in $avr_dir (TILDE_FORCE_FAIL=$force, TILDE_AVR_SPLIT_TESTS=$split)"
configure "$avr_dir" . -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake \
  -DTILDE_FORCE_FAIL=$force -DTILDE_AVR_SPLIT_TESTS=$split
if [[ $split == ON ]]; then
  mapfile -t images < <(ninja -C "$avr_dir" -t targets all | sed -n 's/^\(tilde_tests_avr_[A-Za-z0-9_]*\): phony$/\1/p' | sort -u)
else
  images=(tilde_tests_avr)
fi
if [[ ${#images[@]} -eq 0 ]]; then
  log "no AVR test images defined"; exit 2
fi
if [[ $expect_fail -eq 1 ]]; then
  ninja -C "$avr_dir" "${images[@]}"
else
  ninja -C "$avr_dir" all "${images[@]}"  # all: the TeleHand sketch too
fi

# 2. The native simavr runner.
mkdir -p build
if configure build/native . 2>build/native-configure.log; then
  ninja -C build/native avr_test_runner
  runner=build/native/firmware/sim/avr_test_runner
else
  log "native tree does not configure (see build/native-configure.log); building firmware/sim alone in build/sim"
  configure build/sim firmware/sim
  ninja -C build/sim avr_test_runner
  runner=build/sim/avr_test_runner
fi

# 3. Run every image.
status=0
for image in "${images[@]}"; do
  elf="$avr_dir/firmware/test/targets/avr/$image.elf"
  out="$avr_dir/$image.out"
  log "simavr: $runner --timeout-s $timeout_s $elf"
  set +e
  "$runner" --timeout-s "$timeout_s" "$elf" | tee "$out"
  rc=${PIPESTATUS[0]}
  set -e
  if [[ $expect_fail -eq 0 ]]; then
    if [[ $rc -eq 0 ]]; then log "$image: passed"; else log "$image: FAILED (runner exit $rc)"; (( rc > status )) && status=$rc; fi
  elif [[ $rc -eq 1 ]] && grep -q '^FAIL forced failure at ' "$out"; then
    log "$image: expect-fail OK, the forced failure failed the run (runner exit 1)"
  else
    log "$image: expect-fail BROKEN: runner exit $rc, forced-failure lines: $(grep -c '^FAIL forced failure' "$out" || true)"
    status=1
  fi
done

if [[ $expect_fail -eq 0 ]]; then
  if [[ $status -eq 0 ]]; then log "AVR tests passed (${#images[@]} image(s))"; else log "AVR tests FAILED"; fi
else
  if [[ $status -eq 0 ]]; then log "expect-fail self-check OK"; else log "expect-fail self-check BROKEN"; fi
fi
exit "$status"
