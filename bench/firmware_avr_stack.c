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

/* ---- protobuf by hand (an independent writer and reader, not the firmware's nanopb) -------- */
typedef struct { uint8_t *buf; size_t len, cap; } pbw_t;

static void pbw_init(pbw_t *w, uint8_t *buf, size_t cap) { w->buf = buf; w->len = 0; w->cap = cap; }
static void put(pbw_t *w, uint8_t b) { if (w->len < w->cap) w->buf[w->len++] = b; }
static void varint(pbw_t *w, uint32_t v) { do { put(w, (uint8_t)((v & 0x7F) | (v > 0x7F ? 0x80 : 0))); v >>= 7; } while (v); }
static void pbw_uint32(pbw_t *w, uint32_t field, uint32_t v) { if (v) { varint(w, field << 3); varint(w, v); } }
static void pbw_bytes(pbw_t *w, uint32_t field, const uint8_t *d, size_t n)
{
    varint(w, (field << 3) | 2);
    varint(w, (uint32_t)n);
    while (n--) put(w, *d++);
}
static void pbw_string(pbw_t *w, uint32_t field, const char *s) { pbw_bytes(w, field, (const uint8_t *)s, strlen(s)); }
/* A submessage: its bytes are written into a scratch writer, then copied in as bytes. */
static void pbw_msg(pbw_t *w, uint32_t field, const pbw_t *m) { pbw_bytes(w, field, m->buf, m->len); }

/* Read one varint at *p (< end); 0 on a truncated one. */
static uint32_t get_varint(const uint8_t **p, const uint8_t *end)
{
    uint32_t v = 0;
    int shift = 0;
    while (*p < end) {
        uint8_t b = *(*p)++;
        if (shift < 32) v |= (uint32_t)(b & 0x7F) << shift;
        shift += 7;
        if (!(b & 0x80)) return v;
    }
    return 0;
}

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
    pbw_bytes(&w, body, NULL, 0);
    queue_frame(&w);
}

static void cmd_plan(uint32_t seq, uint32_t plan_id, uint32_t mode, int steps)
{
    static const char *names[] = {"R", "T1", "T2", "T3", "T4"};
    uint8_t b[512], p[512], st[32];
    pbw_t w, pm, sm;
    int i;
    pbw_init(&pm, p, sizeof p);
    pbw_uint32(&pm, 1, plan_id);
    pbw_uint32(&pm, 2, mode);
    for (i = 0; i < steps; i++) {
        pbw_init(&sm, st, sizeof st);
        pbw_string(&sm, 1, names[i % 5]);
        pbw_uint32(&sm, 2, (uint32_t)(1 + i % 3));
        pbw_msg(&pm, 3, &sm);
    }
    pbw_init(&w, b, sizeof b);
    pbw_uint32(&w, 1, seq);
    pbw_msg(&w, 11, &pm);
    queue_frame(&w);
}

static void cmd_states(uint32_t seq, uint32_t plan_id, uint32_t mode, int n)
{
    uint8_t b[256], p[256], st[64];
    pbw_t w, pm;
    int i;
    for (i = 0; i < n; i++) st[i] = (uint8_t)((i * 7) % 16);
    pbw_init(&pm, p, sizeof p);
    pbw_uint32(&pm, 1, plan_id);
    pbw_uint32(&pm, 2, mode);
    pbw_bytes(&pm, 3, st, (size_t)n);
    pbw_init(&w, b, sizeof b);
    pbw_uint32(&w, 1, seq);
    pbw_msg(&w, 12, &pm);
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
        if (rx_from_avr[i] != 0) continue;
        if (i - start > sizeof f) { start = i + 1; continue; }
        memcpy(f, rx_from_avr + start, i - start);
        n = cobs_decode_inplace(f, i - start);
        start = i + 1;
        if (n < 2 || crc16_ccitt_false(f, (size_t)n - 2) != (f[n - 2] | (f[n - 1] << 8))) continue;
        (*frames)++;
        {
            /* Envelope: field 21 = Nack, 24 = Status (whose field 12 is stack_free). */
            const uint8_t *q = f, *end = f + n - 2;
            while (q < end) {
                uint32_t key = get_varint(&q, end), len;
                if ((key & 7) == 0) { get_varint(&q, end); continue; }
                if ((key & 7) != 2) break;
                len = get_varint(&q, end);
                if (len > (uint32_t)(end - q)) break;
                if ((key >> 3) == 21) (*nacks)++;
                if ((key >> 3) == 24) {
                    const uint8_t *s = q, *s_end = q + len;
                    result = 0;
                    while (s < s_end) {
                        uint32_t k = get_varint(&s, s_end);
                        uint32_t v;
                        if ((k & 7) != 0) break;
                        v = get_varint(&s, s_end);
                        if ((k >> 3) == 12) result = v;
                    }
                }
                q += len;
            }
        }
    }
    return result;
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : ".pio/build/uno/firmware.elf";
    const char *mcu = argc > 2 ? argv[2] : "atmega328p"; /* mega: atmega2560 */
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
    snprintf(fw.mmcu, sizeof fw.mmcu, "%s", mcu);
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

    /* After each command a GetStatus: its stack_free is the low point so far, so the profile
     * shows which command went deepest. */
#define MEASURE(label)                                                       \
    do {                                                                     \
        cmd_empty(seq++, 16);                                                \
        run_ms(avr, in, 50);                                                 \
        printf("  after %-34s %ld B never touched\n", label, last_stack_free(&frames, &nacks)); \
    } while (0)
    run_ms(avr, in, 50);                    /* boot */
    MEASURE("boot + GetStatus");
    cmd_empty(seq++, 10);                   /* Hello -> Info (the longest reply) */
    run_ms(avr, in, 40);
    MEASURE("Hello (Info)");
    cmd_plan(seq++, 1, 0, 32);              /* a full plan */
    run_ms(avr, in, 1000);
    MEASURE("a 32-step Plan");
    cmd_plan(seq++, 2, 0, 32);              /* replace it now: STOPPED + STATE_ENTERED */
    run_ms(avr, in, 500);
    MEASURE("a 32-step Plan, REPLACE_NOW");
    cmd_plan(seq++, 3, 2, 31);              /* replace after the step */
    run_ms(avr, in, 200);
    MEASURE("a 31-step Plan, REPLACE_AFTER_STEP");
    cmd_states(seq++, 4, 0, 64);            /* a state sequence, replacing now */
    run_ms(avr, in, 200);
    MEASURE("64 states, REPLACE_NOW");
    cmd_states(seq++, 4, 3, 64);            /* appended */
    run_ms(avr, in, 1200);
    MEASURE("64 states, APPEND");
    cmd_empty(seq++, 13);                   /* Stop */
    run_ms(avr, in, 100);
    MEASURE("Stop");

    free_b = last_stack_free(&frames, &nacks);
    if (free_b < 0) {
        fprintf(stderr, "firmware_avr_stack: no Status reply (%d frames received)\n", frames);
        return 1;
    }
    printf("%s image %s in simavr: %d frames received, %d Nacks\n", mcu, path, frames, nacks);
    printf("stack_free after Hello, 3 full plans, 2 state chunks, Stop: %ld bytes never touched\n", free_b);
    if (nacks) {
        fprintf(stderr, "firmware_avr_stack: %d commands were refused: the heaviest paths did not run\n", nacks);
        return 1;
    }
    return 0;
}
