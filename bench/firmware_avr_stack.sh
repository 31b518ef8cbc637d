#!/usr/bin/env bash
# Stack headroom of an AVR image, measured in simavr (Debian's simavr + libsimavr-dev).
#   bench/firmware_avr_stack.sh [path/to/firmware.elf [mcu]]   (default .pio/build/uno/firmware.elf atmega328p)
# Prints the bytes of RAM the stack never touched after the heaviest frames
# (bench/firmware_avr_stack.c); scripts/firmware_size.sh runs it for every board.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"
elf=${1:-.pio/build/uno/firmware.elf}
mcu=${2:-atmega328p}
[ -f "$elf" ] || scripts/pio run -s -e uno
runner=.pio/bench/avr_stack
mkdir -p .pio/bench
if [ ! -x "$runner" ] || [ bench/firmware_avr_stack.c -nt "$runner" ]; then
  gcc -O2 -std=gnu99 -Ifirmware/core bench/firmware_avr_stack.c firmware/core/cobs.c \
      firmware/core/crc16.c -lsimavr -o "$runner"
fi
"$runner" "$elf" "$mcu"
