/* The firmware: frames in, commands executed, replies and events out. Portable: a board's
 * main loop calls fw_rx() with the serial bytes it received and fw_poll() as often as it can.
 *
 *   fw_t fw;                      // one instance, statically allocated
 *   fw_init(&fw, &hal, 1);        // sends EVENT_BOOT
 *   for (;;) { fw_rx(&fw, bytes, n); fw_poll(&fw); }
 */
#ifndef FW_FIRMWARE_H
#define FW_FIRMWARE_H
#include <stddef.h>
#include <stdint.h>
#include "config.h"
#include "executor.h"
#include "hal.h"
#ifdef __cplusplus
extern "C" {
#endif

/* Largest message payload (protobuf bytes, without CRC) the receive buffer can hold. */
#define FW_MAX_PAYLOAD (TSR_RX_BUF - 2 - (TSR_RX_BUF + 253) / 254)

typedef struct {
    uint32_t frames_ok, frames_bad_crc, frames_undecodable, frames_too_long;
} fw_counters_t;

typedef struct fw {
    const fw_hal_t *hal;
    exec_t exec;
    uint32_t clock_speed;

    /* Receive: one buffer; frames are COBS-decoded in place and replies encoded into it. */
    uint8_t rx[TSR_RX_BUF];
    uint16_t rx_len;
    uint8_t rx_overflow;
    fw_counters_t counters;

    uint32_t watchdog_ms;
    uint32_t last_host_ms;   /* time of the last valid frame */

    /* Idempotent resend: the last command's seq and what was answered. */
    uint32_t last_seq;
    uint16_t last_crc;       /* CRC of its message bytes: a resend is the same bytes */
    uint8_t last_reply;      /* envelope tag of the reply (Ack, Nack, Info, Status) */
    uint8_t last_error;
    uint32_t last_detail;

    /* The command being decoded: first problem found, items counted, second pass running. */
    uint16_t check_n;
    uint8_t check_error;
    uint8_t committing;
    uint32_t check_detail;
} fw_t;

void fw_init(fw_t *fw, const fw_hal_t *hal, uint32_t clock_speed);
void fw_rx(fw_t *fw, const uint8_t *data, size_t len);
void fw_poll(fw_t *fw);
void fw_set_watchdog(fw_t *fw, uint32_t watchdog_ms);

/* For tools and tests: COBS(msg + CRC-16 LE) + 0x00 into out; the frame length, or 0 if it
 * does not fit (out needs len + len/254 + 4 bytes at least). */
size_t fw_frame(const uint8_t *msg, size_t len, uint8_t *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif
