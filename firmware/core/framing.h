/* Framing (docs/protocol.md, "Framing"): bytes from the line into frames, and a message out as
 * one frame.  frame = COBS(message || CRC-16/CCITT-FALSE(message), little-endian) || 0x00.
 *
 * Receiving uses one buffer of TSR_RX_BUF bytes: the encoded bytes of a frame, without its
 * 0x00, are collected there and COBS-decoded in place, so the message is read where it lies. */
#ifndef FW_FRAMING_H
#define FW_FRAMING_H
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include "config.h"
#include "fw_error.h"
#include "hal.h"
#ifdef __cplusplus
extern "C" {
#endif

/* The largest message (protobuf bytes; CRC, COBS overhead and the 0x00 not counted) a frame may
 * carry: Info.max_frame. Any message of at most this many bytes fits the receive buffer once
 * encoded, whatever its bytes (COBS adds at most 1 byte per 254 plus 1); a longer message is
 * refused whatever its bytes, so the limit does not depend on how many zeros a message holds. */
#define FRAME_MAX_MESSAGE (TSR_RX_BUF - 2 - (TSR_RX_BUF + 253) / 254)

typedef struct {
    uint8_t buf[TSR_RX_BUF];
    uint16_t len;       /* encoded bytes collected for the frame in progress */
    uint8_t overflow;   /* the frame in progress did not fit: its bytes are dropped up to 0x00 */
} frame_rx_t;

/* One frame's message, inside frame_rx_t.buf (valid until the next byte is pushed). */
typedef struct {
    uint8_t *msg;
    size_t len;
    uint16_t crc;       /* the frame's CRC: the identity of the message bytes (resend check) */
} frame_t;

void frame_rx_init(frame_rx_t *rx);

/* Take one byte from the line. True when it closed a frame (a 0x00 after at least one byte):
 * call frame_open() then, before the next byte. A lone 0x00 closes nothing. */
bool frame_rx_byte(frame_rx_t *rx, uint8_t b);

/* The message of the frame just closed, checked: false with err = ERROR_FRAME_TOO_LONG (detail
 * TSR_RX_BUF: more encoded bytes than the buffer, or a message over FRAME_MAX_MESSAGE),
 * ERROR_UNDECODABLE (not COBS: a code byte whose block runs past the frame's end) or
 * ERROR_BAD_CRC (fewer than 2 bytes after COBS, or a CRC mismatch), checked in that order.
 * Leaves the receiver ready for the next frame either way. */
bool frame_open(frame_rx_t *rx, frame_t *out, fw_error_t *err);

/* Send msg[0..len) as one frame. The buffer must have 2 spare bytes after len (the CRC is
 * written there, so the frame streams out without a copy). */
void frame_send(const fw_hal_t *hal, uint8_t *msg, size_t len);

/* For tools and tests: the frame of msg[0..len) into out; its length with the 0x00, or 0 if
 * it does not fit (out needs len + len/254 + 4 bytes) or len > TSR_RX_BUF. */
size_t fw_frame(const uint8_t *msg, size_t len, uint8_t *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif
