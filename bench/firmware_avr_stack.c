/* Stack headroom of the real uno image, measured: runs .pio/build/uno/firmware.elf in simavr,
 * drives it over its simulated UART through the heaviest commands (Hello -> Info, a full
 * 32-step Plan replacing a running one, a 64-state StateSequence, appends, Stop, Status), then
 * asks for Status and prints stack_free: the bytes of RAM between the static data and the
 * lowest point the stack ever reached, painted at reset by the firmware (hal/arduino).
 * Built and run by bench/firmware_avr_stack.sh. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>

#include "cobs.h"
#include "crc16.h"
#include "pbreader.h"
#include "pbwriter.h"

static uint8_t rx_from_avr[65536];
static size_t rx_len;
static uint8_t to_avr[8192];
static size_t to_len, to_pos;

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (rx_len < sizeof rx_from_avr) rx_from_avr[rx_len++] = (uint8_t)value;
}

static void queue_frame(pbw_t *w)
{
    uint16_t crc = crc16_ccitt_false(w->buf, w->len);
    uint8_t tmp[1024];
    memcpy(tmp, w->buf, w->len);
    tmp[w->len] = crc & 0xFF;
    tmp[w->len + 1] = crc >> 8;
    to_len += cobs_encode(tmp, w->len + 2, to_avr + to_len, sizeof to_avr - to_len);
    to_avr[to_len++] = 0;
}

static void cmd_empty(uint32_t seq, uint32_t body)
{
    uint8_t b[64];
    pbw_t w;
    pbw_init(&w, b, sizeof b);
    pbw_uint32(&w, 1, seq);
    pbw_end(&w, pbw_begin(&w, body));
    queue_frame(&w);
}

static void cmd_plan(uint32_t seq, uint32_t plan_id, uint32_t mode, int steps)
{
    static const char *names[] = {"R", "T1", "T2", "T3", "T4"};
    uint8_t b[512];
    pbw_t w;
    size_t m, s;
    int i;
    pbw_init(&w, b, sizeof b);
    pbw_uint32(&w, 1, seq);
    m = pbw_begin(&w, 11);
    pbw_uint32(&w, 1, plan_id);
    pbw_uint32(&w, 2, mode);
    for (i = 0; i < steps; i++) {
        s = pbw_begin(&w, 3);
        pbw_string(&w, 1, names[i % 5]);
        pbw_uint32(&w, 2, 1 + i % 3);
        pbw_end(&w, s);
    }
    pbw_end(&w, m);
    queue_frame(&w);
}

static void cmd_states(uint32_t seq, uint32_t plan_id, uint32_t mode, int n)
{
    uint8_t b[256], st[64];
    pbw_t w;
    size_t m;
    int i;
    for (i = 0; i < n; i++) st[i] = (uint8_t)((i * 7) % 16);
    pbw_init(&w, b, sizeof b);
    pbw_uint32(&w, 1, seq);
    m = pbw_begin(&w, 12);
    pbw_uint32(&w, 1, plan_id);
    pbw_uint32(&w, 2, mode);
    pbw_bytes(&w, 3, st, (size_t)n);
    pbw_end(&w, m);
    queue_frame(&w);
}

/* Run the simulated board for ms of its time, feeding queued bytes at the line rate. */
static void run_ms(avr_t *avr, avr_irq_t *in, double ms)
{
    avr_cycle_count_t end = avr->cycle + (avr_cycle_count_t)(ms * 16000.0);
    avr_cycle_count_t next_byte = avr->cycle;
    while (avr->cycle < end) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "firmware_avr_stack: the simulated board stopped (state %d)\n", state);
            exit(1);
        }
        if (to_pos < to_len && avr->cycle >= next_byte) {
            avr_raise_irq(in, to_avr[to_pos++]);
            next_byte = avr->cycle + 1389; /* one byte at 115200 baud, 16 MHz */
        }
    }
}

/* The stack_free of the last Status frame received, or -1. Counts frames and Nacks too. */
static long last_stack_free(int *frames, int *nacks)
{
    long result = -1;
    size_t start = 0, i;
    *frames = *nacks = 0;
    for (i = 0; i < rx_len; i++) {
        uint8_t f[1024];
        long n;
        pbr_t r;
        pbr_field_t fld;
        if (rx_from_avr[i] != 0) continue;
        if (i - start > sizeof f) { start = i + 1; continue; }
        memcpy(f, rx_from_avr + start, i - start);
        n = cobs_decode_inplace(f, i - start);
        start = i + 1;
        if (n < 2 || crc16_ccitt_false(f, (size_t)n - 2) != (f[n - 2] | (f[n - 1] << 8))) continue;
        (*frames)++;
        pbr_init(&r, f, (size_t)n - 2);
        while (pbr_next(&r, &fld) > 0) {
            if (fld.field == 21) (*nacks)++;
            if (fld.field == 24) { /* Status */
                pbr_t s = fld.sub;
                pbr_field_t sf;
                result = 0;
                while (pbr_next(&s, &sf) > 0)
                    if (sf.field == 12) result = sf.value;
            }
        }
    }
    return result;
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : ".pio/build/uno/firmware.elf";
    elf_firmware_t fw;
    avr_t *avr;
    avr_irq_t *in, *out;
    uint32_t flags = 0, seq = 1;
    int frames, nacks;
    long free_b;

    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(path, &fw) != 0) {
        fprintf(stderr, "firmware_avr_stack: cannot read %s (build it: scripts/pio run -e uno)\n", path);
        return 1;
    }
    strcpy(fw.mmcu, "atmega328p");
    fw.frequency = 16000000;
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) return 1;
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    out = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
    avr_irq_register_notify(out, uart_out, NULL);

    run_ms(avr, in, 50);                    /* boot */
    cmd_empty(seq++, 10);                   /* Hello -> Info (the longest reply) */
    run_ms(avr, in, 40);
    cmd_plan(seq++, 1, 0, 32);              /* a full plan */
    run_ms(avr, in, 1000);
    cmd_plan(seq++, 2, 0, 32);              /* replace it now: STOPPED + STATE_ENTERED */
    run_ms(avr, in, 500);
    cmd_plan(seq++, 3, 2, 31);              /* replace after the step */
    run_ms(avr, in, 200);
    cmd_states(seq++, 4, 0, 64);            /* a state sequence, replacing now */
    run_ms(avr, in, 200);
    cmd_states(seq++, 4, 3, 64);            /* appended */
    run_ms(avr, in, 1200);
    cmd_empty(seq++, 13);                   /* Stop */
    run_ms(avr, in, 100);
    cmd_empty(seq++, 16);                   /* GetStatus */
    run_ms(avr, in, 50);

    free_b = last_stack_free(&frames, &nacks);
    if (free_b < 0) {
        fprintf(stderr, "firmware_avr_stack: no Status reply (%d frames received)\n", frames);
        return 1;
    }
    printf("uno image %s in simavr: %d frames received, %d Nacks\n", path, frames, nacks);
    printf("stack_free after Hello, 3 full plans, 2 state chunks, Stop: %ld bytes never touched\n", free_b);
    return 0;
}
