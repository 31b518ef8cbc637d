#!/usr/bin/env bash
# Flash, static RAM and stack headroom of the built AVR images, against the budgets
# (docs/protocol.md, "Implementation notes"): at most 24 KB flash and 1.4 KB static RAM, and a
# stack that leaves at least 400 B of RAM never touched after the heaviest frames, measured in
# simavr (bench/firmware_avr_stack.sh). Exits 1 if a board is over a budget.
#   scripts/firmware_size.sh uno nano mega
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
FLASH_BUDGET=24576     # B
RAM_BUDGET=1433        # B, 1.4 KB
STACK_FREE_MIN=400     # B never touched by the stack
over=0
printf '%-6s %10s %10s %12s %18s  %s\n' env flash_B ram_B stack_free_B "(text data bss)" budget
for e in "$@"; do
  elf="$top/.pio/build/$e/firmware.elf"
  [ -f "$elf" ] || { echo "firmware_size: $elf not built (scripts/pio run -e $e)" >&2; exit 1; }
  read -r text data bss _ < <(avr-size "$elf" | tail -n 1)
  mcu=atmega328p; [ "$e" = mega ] && mcu=atmega2560
  free=$("$top/bench/firmware_avr_stack.sh" "$elf" "$mcu" | sed -n 's/.*: \([0-9]*\) bytes never touched/\1/p')
  [ -n "$free" ] || { echo "firmware_size: no stack figure for $e (bench/firmware_avr_stack.sh $elf $mcu)" >&2; exit 1; }
  verdict=within
  if [ $((text + data)) -gt $FLASH_BUDGET ] || [ $((data + bss)) -gt $RAM_BUDGET ] || [ "$free" -lt $STACK_FREE_MIN ]; then
    verdict=OVER; over=1
  fi
  printf '%-6s %10d %10d %12d %18s  %s (flash %d%%, RAM %d%% of budget; stack free %d B >= %d B)\n' \
    "$e" $((text + data)) $((data + bss)) "$free" "($text $data $bss)" "$verdict" \
    $(( (text + data) * 100 / FLASH_BUDGET )) $(( (data + bss) * 100 / RAM_BUDGET )) "$free" $STACK_FREE_MIN
done
[ $over -eq 0 ] || { echo "firmware_size: a board is over its budget" >&2; exit 1; }
