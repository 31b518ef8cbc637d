#include "pbreader.h"

void pbr_init(pbr_t *r, const uint8_t *data, size_t len)
{
    r->p = data;
    r->end = data + len;
}

static int varint(pbr_t *r, uint32_t *v)
{
    uint32_t x = 0;
    uint8_t shift = 0, b;
    do {
        if (r->p >= r->end || shift >= 70) return 0; /* truncated, or longer than 10 bytes */
        b = *r->p++;
        if (shift < 32) x |= (uint32_t)(b & 0x7F) << shift;
        shift = (uint8_t)(shift + 7);
    } while (b & 0x80);
    *v = x;
    return 1;
}

int pbr_next(pbr_t *r, pbr_field_t *f)
{
    uint32_t key, n;
    size_t left;
    if (r->p >= r->end) return 0;
    if (!varint(r, &key)) return -1;
    f->field = key >> 3;
    f->wire_type = (uint8_t)(key & 7);
    f->value = 0;
    if (f->field == 0) return -1;
    left = (size_t)(r->end - r->p);
    switch (f->wire_type) {
    case 0:
        return varint(r, &f->value) ? 1 : -1;
    case 1:
        if (left < 8) return -1;
        r->p += 8;
        return 1;
    case 5:
        if (left < 4) return -1;
        f->value = (uint32_t)r->p[0] | ((uint32_t)r->p[1] << 8) | ((uint32_t)r->p[2] << 16) |
                   ((uint32_t)r->p[3] << 24);
        r->p += 4;
        return 1;
    case 2:
        if (!varint(r, &n) || n > (uint32_t)(r->end - r->p)) return -1;
        f->sub.p = r->p;
        f->sub.end = r->p + n;
        r->p += n;
        return 1;
    default:
        return -1; /* groups (3, 4) do not exist in proto3; 6 and 7 are invalid */
    }
}

int pbr_check(pbr_t r)
{
    pbr_field_t f;
    int k;
    while ((k = pbr_next(&r, &f)) > 0) {
    }
    return k == 0;
}
