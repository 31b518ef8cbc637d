#!/usr/bin/env bash
# Native cost of handling one full plan frame, against memcpy and framing-only baselines.
#   bench/firmware_frame_cost.sh [frames_per_repeat]
# Generates the gait table and protobuf header into a temporary folder, builds with g++ -O2.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$top"
nanopb_generator.py -q -I proto -f proto/terresoro.options -D "$tmp" proto/terresoro.proto
python3 firmware/tools/gen_gait_table.py gaits/reference.json "$tmp" >/dev/null
PB_FLAGS="-DPB_BUFFER_ONLY -DPB_NO_ERRMSG -DPB_WITHOUT_64BIT"   # as platformio.ini [env]
for f in firmware/core/*.c "$tmp"/gait_table.c "$tmp"/terresoro.pb.c .deps/nanopb/pb_*.c; do
  gcc -O2 -std=c11 $PB_FLAGS -Ifirmware/core -I"$tmp" -I.deps/nanopb -c "$f" -o "$tmp/$(basename "$f").o"
done
g++ -O2 -std=c++14 $PB_FLAGS -Ifirmware/core -I"$tmp" -I.deps/nanopb bench/firmware_frame_cost.cpp "$tmp"/*.o -o "$tmp/frame_cost"
"$tmp/frame_cost" "$@"
