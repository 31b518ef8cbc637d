#!/usr/bin/env bash
# Flash and static RAM of the built AVR images (avr-size), against the board's capacity and
# the project's budget for the uno: at most half of the ATmega328P (16 KB flash, 1 KB RAM).
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
printf '%-6s %10s %10s %12s\n' env flash_B ram_B "(text data bss)"
for e in "$@"; do
  elf="$top/.pio/build/$e/firmware.elf"
  [ -f "$elf" ] || { echo "$e: $elf not built" >&2; exit 1; }
  read -r text data bss _ < <(avr-size "$elf" | tail -n 1)
  printf '%-6s %10d %10d %12s\n' "$e" $((text + data)) $((data + bss)) "($text $data $bss)"
  if [ "$e" = uno ]; then
    verdict=within; { [ $((text + data)) -gt 16384 ] || [ $((data + bss)) -gt 1024 ]; } && verdict=OVER
    printf '       uno budget 16384 B flash / 1024 B RAM: %s (%d%% / %d%% of budget)\n' \
      "$verdict" $(( (text + data) * 100 / 16384 )) $(( (data + bss) * 100 / 1024 ))
  fi
done
