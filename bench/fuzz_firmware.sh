#!/usr/bin/env bash
# Fuzz the firmware core's receive path (frame decoder + command handler + executor) with
# libFuzzer under AddressSanitizer + UndefinedBehaviorSanitizer, for a set time.
#
#   bench/fuzz_firmware.sh [SECONDS]         (default 60; FUZZ_JOBS=N runs N workers)
#
# Builds tests/fuzz/fuzz_firmware.cpp with clang-14 into .pio/fuzz/, seeds a working corpus
# (.pio/fuzz/corpus) from tests/fuzz/corpus (made from docs/protocol-vectors.json by
# tests/fuzz/make_corpus.py), runs, and prints executions, exec/s, coverage and findings.
# A crashing input is written to .pio/fuzz/crash-*; copy it into tests/fuzz/regressions/ (the
# replay suite tests/firmware/test_fuzz_replay runs every file there) once it is fixed.
# A bench, not a CI step: CI runs only the replay.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"
secs=${1:-60}
# FUZZ_CORE: another copy of firmware/core to fuzz (e.g. one with a bug planted on purpose, to
# see that the oracle and the sanitizers catch it); FUZZ_OUT: where to build and keep the corpus.
core=${FUZZ_CORE:-firmware/core}
jobs=${FUZZ_JOBS:-1}
out=${FUZZ_OUT:-.pio/fuzz}
CXX=${CXX:-clang++-14}
CC=${CC:-clang-14}
command -v "$CXX" >/dev/null || { echo "fuzz_firmware: $CXX not found (Debian: clang-14 libclang-rt-14-dev; scripts/setup.sh installs them)" >&2; exit 2; }
[ -f .deps/nanopb/pb.h ] || { echo "fuzz_firmware: .deps/nanopb missing: run scripts/setup.sh" >&2; exit 2; }
mkdir -p "$out/gen" "$out/obj" "$out/corpus"

# The generated code the firmware build makes (pio_codegen.py), made the same way here.
nanopb_generator.py -q -I proto -f proto/terresoro.options -D "$out/gen" proto/terresoro.proto
python3 firmware/tools/gen_gait_table.py gaits/reference.json "$out/gen" >/dev/null

SAN="-fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
INC="-I $core -I $out/gen -I .deps/nanopb"
PB_FLAGS="-DPB_BUFFER_ONLY -DPB_NO_ERRMSG -DPB_WITHOUT_64BIT"   # as platformio.ini [env]
objs=()
# The firmware core and nanopb's runtime it decodes with, both instrumented.
for c in "$core"/*.c "$out/gen/gait_table.c" "$out/gen/terresoro.pb.c" .deps/nanopb/pb_*.c; do
  o="$out/obj/$(basename "${c%.c}").o"
  $CC -g -O1 -DTSR_BOARD_NAME=\"native\" $PB_FLAGS ${SAN/fuzzer,/fuzzer-no-link,} $INC -c "$c" -o "$o"
  objs+=("$o")
done
$CXX -g -O1 -std=c++17 $PB_FLAGS $SAN $INC tests/fuzz/fuzz_firmware.cpp "${objs[@]}" -o "$out/fuzz_firmware"

cp -n tests/fuzz/corpus/* "$out/corpus/" 2>/dev/null || true
seeds=$(ls tests/fuzz/corpus | wc -l)
log="$out/fuzz.log"
echo "fuzz_firmware: $secs s, $jobs worker(s), $seeds seeds; log in $log"
set +e
if [ "$jobs" -gt 1 ]; then
  "$out/fuzz_firmware" -max_total_time="$secs" -max_len=2048 -timeout=10 -print_final_stats=1 \
     -jobs="$jobs" -workers="$jobs" -artifact_prefix="$out/" "$out/corpus" >"$log" 2>&1
else
  "$out/fuzz_firmware" -max_total_time="$secs" -max_len=2048 -timeout=10 -print_final_stats=1 \
     -artifact_prefix="$out/" "$out/corpus" >"$log" 2>&1
fi
rc=$?
set -e
if [ "$jobs" -gt 1 ]; then cat fuzz-*.log >>"$log" 2>/dev/null || true; rm -f fuzz-*.log; fi
set +o pipefail   # a crashed run lacks some of these lines
execs=$(grep -h "stat::number_of_executed_units" "$log" | awk '{s+=$2} END {print s+0}')
rate=$(grep -h "stat::average_exec_per_sec" "$log" | awk '{s+=$2} END {print s+0}')
last=$(grep -h -E "^#[0-9]+" "$log" | tail -1)
cov=$(echo "$last" | grep -o "cov: [0-9]*" | awk '{print $2}')
ft=$(echo "$last" | grep -o "ft: [0-9]*" | awk '{print $2}')
corp=$(echo "$last" | grep -o "corp: [0-9]*" | awk '{print $2}')
[ "$execs" -gt 0 ] || execs=$(echo "$last" | grep -o "^#[0-9]*" | tr -d '#')
crashes=$(find "$out" -maxdepth 1 \( -name 'crash-*' -o -name 'timeout-*' -o -name 'leak-*' -o -name 'oom-*' \) | wc -l)
echo "executions:       $execs"
echo "exec/s:           $rate"
echo "coverage:         ${cov:-?} edges, ${ft:-?} features"
echo "corpus:           ${corp:-?} inputs kept (from $seeds seeds; .pio/fuzz/corpus grows across runs)"
echo "findings:         $crashes (exit $rc)"
if [ "$crashes" -gt 0 ]; then
  find "$out" -maxdepth 1 \( -name 'crash-*' -o -name 'timeout-*' -o -name 'leak-*' -o -name 'oom-*' \)
  grep -h -m3 -E "ERROR:|runtime error|oracle failed" "$log" || true
fi
[ "$crashes" -eq 0 ]
