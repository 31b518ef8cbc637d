/* The firmware: frames in, commands executed, replies and events out. Portable: a board's
 * main loop calls fw_rx() with the serial bytes it received and fw_poll() as often as it can.
 *
 *   fw_t fw;                      // one instance, statically allocated
 *   fw_init(&fw, &hal, 1);        // sends EVENT_BOOT
 *   for (;;) { fw_rx(&fw, bytes, n); fw_poll(&fw); }
 *
 * The core is split by job, as grbl splits protocol.c / gcode.c / report.c:
 *   framing.c   bytes <-> frames (COBS, CRC-16, the receive buffer)
 *   command.c   a frame's message -> a validated command (nanopb's pb_decode)
 *   firmware.c  dispatch: what each command does, resend detection, counters, the watchdog
 *   report.c    replies and events -> messages (nanopb's pb_encode)
 *   executor.c  the plan queue and its schedule; limbs.c the H-bridge outputs */
#ifndef FW_FIRMWARE_H
#define FW_FIRMWARE_H
#include <stddef.h>
#include <stdint.h>
#include "config.h"
#include "executor.h"
#include "framing.h"
#include "hal.h"
#include "report.h"
#ifdef __cplusplus
extern "C" {
#endif

/* Info.max_frame: the largest message accepted (framing.h). */
#define FW_MAX_PAYLOAD FRAME_MAX_MESSAGE

typedef struct fw {
    const fw_hal_t *hal;
    exec_t exec;
    uint32_t clock_speed;
    frame_rx_t rx;
    fw_counters_t counters;   /* each frame received counted in exactly one of the four */
    uint32_t faults;          /* internal failures (never expected; the robot is stopped) */

    uint32_t frame_ms;        /* clock when the frame being handled closed (read once per frame) */
    uint32_t watchdog_ms;
    uint32_t last_host_ms;    /* time of the last CRC-valid frame */

    /* Idempotent resend: the last command answered, by its seq and the CRC of its bytes. */
    uint32_t last_seq;
    uint16_t last_crc;
    uint8_t last_reply;       /* envelope tag of the reply (Ack, Nack, Info, Status) */
    fw_error_t last_error;    /* the Nack's error and detail */
} fw_t;

void fw_init(fw_t *fw, const fw_hal_t *hal, uint32_t clock_speed);
void fw_rx(fw_t *fw, const uint8_t *data, size_t len);
void fw_poll(fw_t *fw);
/* The earliest moment fw_poll has something to do (the executor's next deadline, or the
 * watchdog's firing) into *t; false when nothing is scheduled. Until then, and until a byte
 * arrives, the firmware writes nothing and changes no output: a host that owns the clock
 * (the native program's lockstep mode) need not move it there millisecond by millisecond. */
bool fw_next_deadline(const fw_t *fw, uint32_t *t);
void fw_set_watchdog(fw_t *fw, uint32_t watchdog_ms);

#ifdef __cplusplus
}
#endif
#endif
