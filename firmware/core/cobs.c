#include "cobs.h"
#include <string.h>

size_t cobs_encode_to(const uint8_t *data, size_t len, cobs_sink_t sink, void *ctx)
{
    size_t pos = 0, total = 0;
    /* Each block: a code byte (1 + number of non-zero bytes that follow, at most 254 of them),
     * then those bytes; the zero that ended the block is implied by a code < 0xFF. */
    for (;;) {
        size_t run = 0;
        uint8_t code;
        while (pos + run < len && data[pos + run] != 0 && run < 254) run++;
        code = (uint8_t)(run + 1);
        sink(ctx, &code, 1);
        if (run) sink(ctx, data + pos, run);
        total += 1 + run;
        pos += run;
        if (pos >= len) {
            break;
        }
        if (run == 254) {
            /* A full block implies no zero; if the data ends exactly here we are done, unless
             * the standard trailing (empty) block is needed: handled by the loop test above. */
            continue;
        }
        pos++; /* skip the zero this block stood for */
        if (pos == len) {
            /* data ended with a zero: one more empty block encodes it */
            code = 1;
            sink(ctx, &code, 1);
            total++;
            break;
        }
    }
    return total;
}

typedef struct { uint8_t *out; size_t cap, n; int overflow; } cobs_buf_t;

static void cobs_buf_sink(void *ctx, const uint8_t *data, size_t len)
{
    cobs_buf_t *b = (cobs_buf_t *)ctx;
    if (b->n + len > b->cap) { b->overflow = 1; return; }
    memcpy(b->out + b->n, data, len);
    b->n += len;
}

size_t cobs_encode(const uint8_t *data, size_t len, uint8_t *out, size_t cap)
{
    cobs_buf_t b;
    b.out = out; b.cap = cap; b.n = 0; b.overflow = 0;
    cobs_encode_to(data, len, cobs_buf_sink, &b);
    return b.overflow ? 0 : b.n;
}

long cobs_decode_inplace(uint8_t *buf, size_t len)
{
    size_t in = 0, out = 0;
    while (in < len) {
        uint8_t code = buf[in++];
        size_t i;
        if (code == 0) return -1;
        if (in + (size_t)(code - 1) > len) return -1;
        for (i = 1; i < code; i++) {
            uint8_t c = buf[in++];
            if (c == 0) return -1;
            buf[out++] = c; /* out <= in - 1 always, so this never overwrites unread input */
        }
        if (code != 0xFF && in < len) buf[out++] = 0;
    }
    return (long)out;
}
