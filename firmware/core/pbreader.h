/* A minimal protobuf reader for the firmware's incoming commands. nanopb's decoder needs its
 * message descriptors in RAM (about 300 bytes on an ATmega328P, 30% of the uno's budget) and
 * ~6 KB of flash; the host's commands need only varints and length-delimited fields. Field
 * numbers come from the generated terresoro.pb.h (*_tag macros). Unknown fields are skipped,
 * as protobuf requires; malformed input (truncated varint or length, a group wire type, a
 * field number 0) is an error. */
#ifndef FW_PBREADER_H
#define FW_PBREADER_H
#include <stddef.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    const uint8_t *p, *end;
} pbr_t;

typedef struct {
    uint32_t field;
    uint8_t wire_type; /* 0 varint, 1 fixed64, 2 length-delimited, 5 fixed32 */
    uint32_t value;    /* varint (truncated to 32 bits, as a uint32 field reads it) or fixed32 */
    pbr_t sub;         /* length-delimited: its bytes */
} pbr_field_t;

void pbr_init(pbr_t *r, const uint8_t *data, size_t len);
/* Read the next field: 1 = read, 0 = end of message, -1 = malformed. */
int pbr_next(pbr_t *r, pbr_field_t *f);
/* 1 if the whole message is well-formed (every field readable), else 0. */
int pbr_check(pbr_t r);

#ifdef __cplusplus
}
#endif
#endif
