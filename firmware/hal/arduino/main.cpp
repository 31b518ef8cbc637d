// The Arduino board: the firmware core on an ATmega (uno, nano, mega). Time from millis(),
// frames over the hardware serial port, limbs on H-bridges (two pins each, see config.h).
// No delay() anywhere: loop() drains the serial port into the core and polls the executor.
#include <Arduino.h>

#include "config.h"
#include "firmware.h"

namespace {

const uint8_t PIN_A[FW_LIMBS] = {TSR_LIMB0_A, TSR_LIMB1_A, TSR_LIMB2_A, TSR_LIMB3_A};
const uint8_t PIN_B[FW_LIMBS] = {TSR_LIMB0_B, TSR_LIMB1_B, TSR_LIMB2_B, TSR_LIMB3_B};

fw_t firmware;
fw_hal_t hal;

uint32_t board_millis(void *) { return millis(); }

void board_write(void *, const uint8_t *data, size_t len) { Serial.write(data, len); }

void board_limb(void *, uint8_t limb, uint8_t drive, uint32_t) {
    // Switch the side that turns off first, so both H-bridge inputs are never high together.
    if (drive == LIMB_FORWARD) {
        digitalWrite(PIN_B[limb], LOW);
        digitalWrite(PIN_A[limb], HIGH);
    } else if (drive == LIMB_REVERSE) {
        digitalWrite(PIN_A[limb], LOW);
        digitalWrite(PIN_B[limb], HIGH);
    } else {
        digitalWrite(PIN_A[limb], LOW);
        digitalWrite(PIN_B[limb], LOW);
    }
}

}  // namespace

// ---- stack headroom: paint the free RAM at reset, count what was never overwritten ----------
extern uint8_t _end;     // end of .data + .bss (no heap: nothing here calls malloc)
extern uint8_t __stack;  // top of RAM, where the stack starts growing down
static const uint8_t STACK_PAINT = 0xC5;

extern "C" void stack_paint(void) __attribute__((naked, used, section(".init1")));
extern "C" void stack_paint(void) {
    // Runs before the C runtime is set up (r1 is not yet zero), hence plain assembly.
    __asm volatile(
        "    ldi r30, lo8(_end)\n"
        "    ldi r31, hi8(_end)\n"
        "    ldi r24, 0xC5\n"
        "    ldi r25, hi8(__stack)\n"
        "    rjmp 2f\n"
        "1:  st Z+, r24\n"
        "2:  cpi r30, lo8(__stack)\n"
        "    cpc r31, r25\n"
        "    brlo 1b\n"
        "    breq 1b\n" ::);
}

static uint16_t board_stack_free(void *) {
    const uint8_t *p = &_end;
    uint16_t n = 0;
    while (p <= &__stack && *p == STACK_PAINT) {
        p++;
        n++;
    }
    return n;
}

void setup() {
    for (uint8_t i = 0; i < FW_LIMBS; i++) {
        digitalWrite(PIN_A[i], LOW);
        digitalWrite(PIN_B[i], LOW);
        pinMode(PIN_A[i], OUTPUT);
        pinMode(PIN_B[i], OUTPUT);
    }
    Serial.begin(TSR_BAUD);
    hal.millis = board_millis;
    hal.write = board_write;
    hal.limb = board_limb;
    hal.state = NULL;
    hal.stack_free = board_stack_free;
    hal.ctx = NULL;
    fw_init(&firmware, &hal, 1);  // all limbs coast, EVENT_BOOT
}

void loop() {
    int c;
    // Bounded so a stream of bytes cannot starve the executor.
    for (uint8_t n = 0; n < 64 && (c = Serial.read()) >= 0; n++) {
        uint8_t b = (uint8_t)c;
        fw_rx(&firmware, &b, 1);
    }
    fw_poll(&firmware);
}
