#include "pbwriter.h"
#include <string.h>

void pbw_init(pbw_t *w, uint8_t *buf, size_t cap)
{
    w->buf = buf;
    w->cap = cap;
    w->len = 0;
    w->overflow = 0;
}

static void put(pbw_t *w, uint8_t b)
{
    if (w->len < w->cap) w->buf[w->len++] = b;
    else w->overflow = 1;
}

static void varint(pbw_t *w, uint32_t v)
{
    while (v >= 0x80) {
        put(w, (uint8_t)(v | 0x80));
        v >>= 7;
    }
    put(w, (uint8_t)v);
}

static void tag(pbw_t *w, uint32_t field, uint8_t wire_type) { varint(w, (field << 3) | wire_type); }

void pbw_uint32(pbw_t *w, uint32_t field, uint32_t v)
{
    if (!v) return;
    tag(w, field, 0);
    varint(w, v);
}

void pbw_fixed32(pbw_t *w, uint32_t field, uint32_t v)
{
    if (!v) return;
    tag(w, field, 5);
    put(w, (uint8_t)v);
    put(w, (uint8_t)(v >> 8));
    put(w, (uint8_t)(v >> 16));
    put(w, (uint8_t)(v >> 24));
}

void pbw_bytes(pbw_t *w, uint32_t field, const uint8_t *data, size_t n)
{
    size_t i;
    if (!n) return;
    tag(w, field, 2);
    varint(w, (uint32_t)n);
    for (i = 0; i < n; i++) put(w, data[i]);
}

void pbw_string(pbw_t *w, uint32_t field, const char *s)
{
    pbw_bytes(w, field, (const uint8_t *)s, strlen(s));
}

size_t pbw_begin(pbw_t *w, uint32_t field)
{
    tag(w, field, 2);
    put(w, 0); /* length placeholder: one byte, widened in pbw_end if needed */
    return w->len;
}

void pbw_end(pbw_t *w, size_t mark)
{
    size_t n;
    if (w->overflow || mark == 0 || mark > w->len) { w->overflow = 1; return; }
    n = w->len - mark;
    if (n < 0x80) {
        w->buf[mark - 1] = (uint8_t)n;
        return;
    }
    if (n >= 0x4000 || w->len + 1 > w->cap) { w->overflow = 1; return; }
    /* a two-byte length: shift the content up by one */
    memmove(w->buf + mark + 1, w->buf + mark, n);
    w->buf[mark - 1] = (uint8_t)(n | 0x80);
    w->buf[mark] = (uint8_t)(n >> 7);
    w->len++;
}
