/* The small interface through which the portable core meets a board: time, serial bytes out,
 * limb outputs. Serial bytes in are pushed by the board into fw_rx(). The Arduino build
 * (firmware/hal/arduino) and the native build (firmware/hal/native) each fill one of these;
 * the unit tests fill one with a fake clock and recorded outputs. */
#ifndef FW_HAL_H
#define FW_HAL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

enum { LIMB_COAST = 0, LIMB_FORWARD = 1, LIMB_REVERSE = 2 };
#define FW_LIMBS 4

typedef struct fw_hal {
    uint32_t (*millis)(void *ctx);
    void (*write)(void *ctx, const uint8_t *data, size_t len);
    /* Set one limb's H-bridge. t_ms is the scheduled firmware time of the change (equal to or
     * slightly before millis() when the loop was late), so traces carry exact times. */
    void (*limb)(void *ctx, uint8_t limb, uint8_t drive, uint32_t t_ms);
    /* Optional (may be NULL): a curl state was entered at t_ms (for traces). */
    void (*state)(void *ctx, uint8_t state, uint32_t t_ms);
    /* Optional (may be NULL): stack bytes never used since boot, for Status. */
    uint16_t (*stack_free)(void *ctx);
    void *ctx;
} fw_hal_t;

#ifdef __cplusplus
}
#endif
#endif
