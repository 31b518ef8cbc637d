/* Limb outputs: turn "this curl state is entered" into H-bridge commands. Only limbs whose bit
 * changes are switched: a newly curled limb is driven forward and held; a newly released limb
 * is driven in reverse for unspool_ms (to unwind the tendon) and then coasted. */
#ifndef FW_LIMBS_H
#define FW_LIMBS_H
#include <stdbool.h>
#include <stdint.h>
#include "hal.h"
#ifdef __cplusplus
extern "C" {
#endif

/* State bit of limb i: limb 0 is the most significant of the 4 bits. */
#define LIMB_BIT(i) ((uint8_t)(0x8u >> (i)))

typedef struct {
    const fw_hal_t *hal;
    uint16_t unspool_ms;
    uint8_t curled;      /* 4-bit state the outputs currently hold */
    uint8_t unspooling;  /* 4-bit mask of limbs driven in reverse right now */
    uint32_t unspool_end[FW_LIMBS];
} limbs_t;

void limbs_init(limbs_t *l, const fw_hal_t *hal, uint16_t unspool_ms, uint32_t now); /* all coast */
void limbs_apply(limbs_t *l, uint8_t state, uint32_t t);  /* enter a curl state at time t */
void limbs_poll(limbs_t *l, uint32_t now);                 /* end unspool pulses that are due */
/* The end of the earliest unspool pulse into *t; false when no limb is unspooling. */
bool limbs_next_deadline(const limbs_t *l, uint32_t *t);

#ifdef __cplusplus
}
#endif
#endif
