/* Replies and events out (grbl's report.c): each one a terresoro.Envelope encoded by nanopb's
 * pb_encode into a buffer and sent as one frame (framing.h). */
#ifndef FW_REPORT_H
#define FW_REPORT_H
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include "executor.h"
#include "hal.h"
#ifdef __cplusplus
extern "C" {
#endif

/* What Status reports besides the executor's own state. */
typedef struct {
    uint32_t frames_ok, frames_bad_crc, frames_undecodable, frames_too_long;
} fw_counters_t;

typedef struct {
    uint32_t transition_ms, watchdog_ms, clock_speed;
} report_info_t;

/* Ack, or Nack(error, detail) when error != 0, with the command's seq (0: unknown). */
bool report_ack(const fw_hal_t *hal, uint32_t seq, uint8_t error, uint32_t detail);
/* Info and Status are built in buf (cap bytes, e.g. the receive buffer once its command has
 * been read): the one buffer large enough for them. */
bool report_info(const fw_hal_t *hal, uint8_t *buf, size_t cap, uint32_t seq, const report_info_t *info);
bool report_status(const fw_hal_t *hal, uint8_t *buf, size_t cap, uint32_t seq, const exec_t *e,
                   const fw_counters_t *counters, uint32_t now);
bool report_event(const fw_hal_t *hal, const exec_event_t *ev);

#ifdef __cplusplus
}
#endif
#endif
