#!/usr/bin/env bash
# Stack headroom of the uno image, measured in simavr (Debian's simavr + libsimavr-dev).
#   bench/firmware_avr_stack.sh [path/to/firmware.elf]     (default .pio/build/uno/firmware.elf)
# Also prints the image's flash and static RAM (avr-size) for the same figures in one place.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"
elf=${1:-.pio/build/uno/firmware.elf}
[ -f "$elf" ] || scripts/pio run -s -e uno
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
gcc -O2 -std=gnu99 -Ifirmware/core bench/firmware_avr_stack.c firmware/core/cobs.c \
    firmware/core/crc16.c firmware/core/pbreader.c firmware/core/pbwriter.c \
    -lsimavr -o "$tmp/avr_stack"
read -r text data bss _ < <(avr-size "$elf" | tail -n 1)
echo "flash $((text + data)) B of 16384 B budget, static RAM $((data + bss)) B of 1024 B budget (2048 B on chip)"
"$tmp/avr_stack" "$elf"
