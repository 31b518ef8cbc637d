/* Consistent Overhead Byte Stuffing: removes every 0x00 from a block so 0x00 can delimit
 * frames. Encoding streams straight to the serial writer (no output buffer); decoding works
 * in place in the receive buffer. */
#ifndef FW_COBS_H
#define FW_COBS_H
#include <stddef.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

typedef void (*cobs_sink_t)(void *ctx, const uint8_t *data, size_t len);

/* Emit COBS(data) (without the trailing 0x00) through sink; returns the encoded length. */
size_t cobs_encode_to(const uint8_t *data, size_t len, cobs_sink_t sink, void *ctx);

/* Encode into out (capacity cap >= len + len/254 + 1); returns the length or 0 if it does
 * not fit. Used by tests and tools. */
size_t cobs_encode(const uint8_t *data, size_t len, uint8_t *out, size_t cap);

/* Decode buf[0..len) in place; returns the decoded length, or -1 if the block is not valid
 * COBS (a zero byte inside, or a code that runs past the end). */
long cobs_decode_inplace(uint8_t *buf, size_t len);

#ifdef __cplusplus
}
#endif
#endif
