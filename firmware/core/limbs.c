#include "limbs.h"

static int due(uint32_t now, uint32_t deadline) { return (int32_t)(now - deadline) >= 0; }

void limbs_init(limbs_t *l, const fw_hal_t *hal, uint16_t unspool_ms, uint32_t now)
{
    uint8_t i;
    l->hal = hal;
    l->unspool_ms = unspool_ms;
    l->curled = 0;
    l->unspooling = 0;
    for (i = 0; i < FW_LIMBS; i++) {
        l->unspool_end[i] = now;
        hal->limb(hal->ctx, i, LIMB_COAST, now);
    }
}

void limbs_apply(limbs_t *l, uint8_t state, uint32_t t)
{
    uint8_t i, changed = (uint8_t)((state ^ l->curled) & 0x0F);
    limbs_poll(l, t); /* a pulse that ended before t is logged before what happens at t */
    for (i = 0; i < FW_LIMBS; i++) {
        uint8_t bit = LIMB_BIT(i);
        if (!(changed & bit)) continue;
        if (state & bit) {
            l->unspooling &= (uint8_t)~bit;
            l->hal->limb(l->hal->ctx, i, LIMB_FORWARD, t);
        } else if (l->unspool_ms == 0) {
            l->hal->limb(l->hal->ctx, i, LIMB_COAST, t);
        } else {
            l->unspooling |= bit;
            l->unspool_end[i] = t + l->unspool_ms;
            l->hal->limb(l->hal->ctx, i, LIMB_REVERSE, t);
        }
    }
    l->curled = (uint8_t)(state & 0x0F);
}

bool limbs_next_deadline(const limbs_t *l, uint32_t *t)
{
    uint8_t i;
    bool any = false;
    for (i = 0; i < FW_LIMBS; i++) {
        if (!(l->unspooling & LIMB_BIT(i))) continue;
        if (!any || (int32_t)(l->unspool_end[i] - *t) < 0) *t = l->unspool_end[i];
        any = true;
    }
    return any;
}

void limbs_poll(limbs_t *l, uint32_t now)
{
    uint8_t i;
    if (!l->unspooling) return;
    for (i = 0; i < FW_LIMBS; i++) {
        uint8_t bit = LIMB_BIT(i);
        if ((l->unspooling & bit) && due(now, l->unspool_end[i])) {
            l->unspooling &= (uint8_t)~bit;
            l->hal->limb(l->hal->ctx, i, LIMB_COAST, l->unspool_end[i]);
        }
    }
}
