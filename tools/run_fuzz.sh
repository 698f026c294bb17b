#!/usr/bin/env bash
# Builds and runs the libFuzzer harness for the streaming frame decoder.
#
#   tools/run_fuzz.sh                 # 1,000,000 runs, max_len 512, seeded from golden.json
#   FUZZ_RUNS=100000 tools/run_fuzz.sh
#   tools/run_fuzz.sh -max_total_time=300   # extra arguments go to libFuzzer
#   tools/run_fuzz.sh build/fuzz/artifacts/crash-...   # replay one input
#
# The harness is built with clang (the native tree uses gcc) straight from the
# sources into build/fuzz/. The corpus lives in build/fuzz/corpus/: the golden
# frames, rejects and COBS vectors are (re)written there on every run and libFuzzer
# adds what it finds. Exits non-zero on any finding (crash, sanitizer report, a
# failed check in the harness, leak or timeout); the input is left in
# build/fuzz/artifacts/.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${FUZZ_BUILD:-$ROOT/build/fuzz}"
RUNS="${FUZZ_RUNS:-1000000}"
MAX_LEN="${FUZZ_MAX_LEN:-512}"

CXX="${FUZZ_CXX:-}"
if [[ -z "$CXX" ]]; then
  for c in clang++ clang++-18 clang++-17 clang++-16 clang++-15 clang++-14; do
    if command -v "$c" >/dev/null 2>&1; then CXX="$c"; break; fi
  done
fi
if [[ -z "$CXX" ]]; then
  echo "run_fuzz: no clang++ found (libFuzzer needs clang; install clang and libclang-rt-dev)" >&2
  exit 2
fi
PY="$ROOT/.venv/bin/python"
[[ -x "$PY" ]] || PY="$(command -v python3)"

mkdir -p "$OUT/corpus" "$OUT/artifacts"
BIN="$OUT/fuzz_decoder"

# Harness and protocol sources get the project's strict warnings (-Werror on every
# target, clang included) and the same sanitizers, so every access is checked.
SAN=(-std=c++17 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I"$ROOT/firmware/common")
WARN=(-Wall -Wextra -Wshadow -Wconversion -Wsign-conversion -Werror)
echo "run_fuzz: building $BIN with $CXX"
mkdir -p "$OUT/obj"
OBJS=()
"$CXX" "${SAN[@]}" "${WARN[@]}" \
  -c "$ROOT/firmware/test/fuzz/fuzz_decoder.cpp" -o "$OUT/obj/fuzz_decoder.o"
OBJS+=("$OUT/obj/fuzz_decoder.o")
for src in "$ROOT"/firmware/common/protocol/*.cpp; do
  obj="$OUT/obj/$(basename "${src%.cpp}").o"
  "$CXX" "${SAN[@]}" "${WARN[@]}" -c "$src" -o "$obj"
  OBJS+=("$obj")
done
"$CXX" "${SAN[@]}" "${OBJS[@]}" -o "$BIN"

# Replay mode: arguments that are files are run once each, no fuzzing.
if [[ $# -gt 0 && -f "$1" ]]; then
  exec "$BIN" "$@"
fi

"$PY" - "$ROOT/protocol/golden.json" "$OUT/corpus" <<'EOF'
import json, pathlib, sys
golden = json.loads(pathlib.Path(sys.argv[1]).read_text())
out = pathlib.Path(sys.argv[2])
seeds = {}
for f in golden["frames"]:
    seeds["frame-" + f["name"]] = bytes.fromhex(f["wire"])
for r in golden["rejects"]:
    seeds["reject-" + r["name"]] = bytes.fromhex(r["wire"])
for c in golden["cobs"]:
    seeds["cobs-" + c["name"]] = bytes.fromhex(c["encoded"]) + b"\x00"
# A stream: every frame back to back, with a reject between each pair.
rejects = [bytes.fromhex(r["wire"]) for r in golden["rejects"] if len(r["wire"]) < 400]
stream = b""
for i, f in enumerate(golden["frames"]):
    stream += bytes.fromhex(f["wire"]) + rejects[i % len(rejects)]
seeds["stream-all"] = stream
for name, data in seeds.items():
    (out / f"seed-{name}").write_bytes(data)
print(f"run_fuzz: {len(seeds)} seeds in {out}")
EOF

LOG="$OUT/fuzz.log"
echo "run_fuzz: $RUNS runs, max_len $MAX_LEN"
start=$(date +%s.%N)
set +e
"$BIN" -runs="$RUNS" -max_len="$MAX_LEN" -print_final_stats=1 -artifact_prefix="$OUT/artifacts/" \
  "$@" "$OUT/corpus" >"$LOG" 2>&1
rc=$?
set -e
end=$(date +%s.%N)

execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$LOG" | tail -n 1)
rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$LOG" | tail -n 1)
corpus=$(find "$OUT/corpus" -type f | wc -l)
wall=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')
if [[ $rc -ne 0 ]]; then
  tail -n 60 "$LOG" >&2
  echo "run_fuzz: FAILED (exit $rc) after ${execs:-?} execs; input saved under $OUT/artifacts/, log $LOG" >&2
  exit 1
fi
grep -E '^(#[0-9]+ *DONE|Done )' "$LOG" || true
echo "run_fuzz: OK: ${execs:-?} execs in ${wall} s (${rate:-?} exec/s), corpus ${corpus} files, log $LOG"
