/* A minimal protobuf writer for the firmware's outgoing messages (Ack, Nack, Info, Event,
 * Status). nanopb's encoder would cost ~3 KB of flash on an ATmega328P for the same bytes;
 * incoming messages are still decoded by nanopb. Field numbers come from the generated
 * terresoro.pb.h (*_tag macros), so the schema is still the one source. Like every proto3
 * encoder, scalar fields equal to 0 and empty strings are left out; submessages that are set
 * are always written (an empty Ack is `a2 01 00`). The tests compare its output byte for byte
 * with the Python protobuf encoding (docs/protocol-vectors.json). */
#ifndef FW_PBWRITER_H
#define FW_PBWRITER_H
#include <stddef.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t *buf;
    size_t cap, len;
    uint8_t overflow; /* set when anything did not fit; the message must then not be sent */
} pbw_t;

void pbw_init(pbw_t *w, uint8_t *buf, size_t cap);
void pbw_uint32(pbw_t *w, uint32_t field, uint32_t v);   /* varint; left out when 0 */
void pbw_fixed32(pbw_t *w, uint32_t field, uint32_t v);  /* left out when 0 */
void pbw_bytes(pbw_t *w, uint32_t field, const uint8_t *data, size_t n); /* left out when n = 0 */
void pbw_string(pbw_t *w, uint32_t field, const char *s);
size_t pbw_begin(pbw_t *w, uint32_t field);              /* open a submessage */
void pbw_end(pbw_t *w, size_t mark);                     /* close it: write its length */

#ifdef __cplusplus
}
#endif
#endif
