#include "report.h"
#include <string.h>
#include "config.h"
#include "framing.h"
#include "gaits.h"
#include "pb_encode.h"
#include "terresoro.pb.h"

/* An enum value copied from the proto equals the generated one. */
#define SAME_VALUE(copy, proto) _Static_assert((int)(copy) == (int)(proto), #copy " != " #proto)

/* The executor's enums are the proto's (its events and states go out as they are). */
SAME_VALUE(EV_BOOT, terresoro_EventKind_EVENT_BOOT);
SAME_VALUE(EV_STATE_ENTERED, terresoro_EventKind_EVENT_STATE_ENTERED);
SAME_VALUE(EV_CYCLE_DONE, terresoro_EventKind_EVENT_CYCLE_DONE);
SAME_VALUE(EV_STEP_DONE, terresoro_EventKind_EVENT_STEP_DONE);
SAME_VALUE(EV_PLAN_DONE, terresoro_EventKind_EVENT_PLAN_DONE);
SAME_VALUE(EV_STOPPED, terresoro_EventKind_EVENT_STOPPED);
SAME_VALUE(_terresoro_EventKind_MAX, terresoro_EventKind_EVENT_STOPPED);
SAME_VALUE(STOPR_NONE, terresoro_StopReason_STOP_NONE);
SAME_VALUE(STOPR_HOST, terresoro_StopReason_STOP_HOST);
SAME_VALUE(STOPR_WATCHDOG, terresoro_StopReason_STOP_WATCHDOG);
SAME_VALUE(STOPR_REPLACED, terresoro_StopReason_STOP_REPLACED);
SAME_VALUE(_terresoro_StopReason_MAX, terresoro_StopReason_STOP_REPLACED);
SAME_VALUE(RUN_KIND_IDLE, terresoro_RunState_RUN_IDLE);
SAME_VALUE(RUN_KIND_GAITS, terresoro_RunState_RUN_GAITS);
SAME_VALUE(RUN_KIND_STATES, terresoro_RunState_RUN_STATES);
SAME_VALUE(_terresoro_RunState_MAX, terresoro_RunState_RUN_STATES);

/* An Envelope {seq, body} is written as its two fields (what pb_encode of a whole Envelope would
 * write, byte for byte), so that no Envelope with its largest-member union sits on the stack
 * while an event is sent from deep inside the executor. */
#define ENVELOPE_OVERHEAD (1 + 5 + 2 + 2) /* seq tag + varint, body tag (2 B for tags 16..), length */

/* Ack, Nack and Event go out of a buffer of this size on the stack. */
#define SMALL_MSG (ENVELOPE_OVERHEAD + terresoro_Event_size)
_Static_assert(terresoro_Nack_size <= terresoro_Event_size, "SMALL_MSG holds a Nack");

/* The body is encoded once, 2 bytes past where its length goes, and moved back by one if its
 * length takes one byte. pb_encode_submessage would encode it twice (a sizing pass first), and
 * nanopb's descriptor walks are what an 8-bit AVR spends its time on: every event of a running
 * plan and every reply costs half as much this way. Bodies are < 16384 B (TSR_RX_BUF). */
static bool send_envelope(const fw_hal_t *hal, uint8_t *buf, size_t cap, uint32_t seq,
                          uint32_t tag, const pb_msgdesc_t *fields, const void *body)
{
    pb_ostream_t s = pb_ostream_from_buffer(buf, cap - 2); /* 2 bytes left for the CRC */
    pb_ostream_t b;
    size_t at, n;
    if (seq && (!pb_encode_tag(&s, PB_WT_VARINT, terresoro_Envelope_seq_tag) || !pb_encode_varint(&s, seq)))
        return false;
    if (!pb_encode_tag(&s, PB_WT_STRING, tag) || s.bytes_written + 2 > s.max_size) return false;
    at = s.bytes_written;
    b = pb_ostream_from_buffer(buf + at + 2, s.max_size - at - 2);
    if (!pb_encode(&b, fields, body)) return false;
    n = b.bytes_written;
    if (n < 0x80) {
        buf[at] = (uint8_t)n;
        memmove(buf + at + 1, buf + at + 2, n);
        frame_send(hal, buf, at + 1 + n);
    } else {
        buf[at] = (uint8_t)(0x80 | (n & 0x7F));
        buf[at + 1] = (uint8_t)(n >> 7);
        frame_send(hal, buf, at + 2 + n);
    }
    return true;
}

bool report_ack(const fw_hal_t *hal, uint32_t seq, uint8_t error, uint32_t detail)
{
    uint8_t buf[SMALL_MSG + 2];
    if (error) {
        terresoro_Nack nack = terresoro_Nack_init_zero;
        nack.error = (terresoro_Error)error;
        nack.detail = detail;
        return send_envelope(hal, buf, sizeof buf, seq, terresoro_Envelope_nack_tag, terresoro_Nack_fields, &nack);
    } else {
        terresoro_Ack ack = terresoro_Ack_init_zero;
        return send_envelope(hal, buf, sizeof buf, seq, terresoro_Envelope_ack_tag, terresoro_Ack_fields, &ack);
    }
}

bool report_event(const fw_hal_t *hal, const exec_event_t *ev)
{
    uint8_t buf[SMALL_MSG + 2];
    terresoro_Event e = terresoro_Event_init_zero;
    e.kind = (terresoro_EventKind)ev->kind;
    e.time_ms = ev->time_ms;
    e.plan_id = ev->plan_id;
    e.step_index = ev->step_index;
    e.cycle_index = ev->cycle_index;
    e.state = ev->state;
    e.reason = (terresoro_StopReason)ev->reason;
    return send_envelope(hal, buf, sizeof buf, 0, terresoro_Envelope_event_tag, terresoro_Event_fields, &e);
}

/* ---- Info ------------------------------------------------------------------------------------ */

/* Encoded size of GaitInfo g as an Info.gaits entry (tag, length, name, states). */
static size_t gait_entry_size(uint8_t g)
{
    char name[GAIT_NAME_MAX + 1];
    size_t body;
    gait_name(g, name);
    body = 2 + strlen(name) + 2 + gait_len(g);
    return 1 + 1 + body; /* body < 128: one length byte */
}

/* Info.gaits from the flash table: as many gaits, in library order, as leave room for the rest
 * of Info in the buffer. Each GaitInfo's length is known beforehand (gait_entry_size), so it is
 * written with one pb_encode instead of pb_encode_submessage's two. */
static bool encode_gaits(pb_ostream_t *s, const pb_field_t *field, void *const *arg)
{
    uint8_t fit = *(const uint8_t *)*arg, g, k;
    for (g = 0; g < fit; g++) {
        terresoro_GaitInfo gi = terresoro_GaitInfo_init_zero;
        uint8_t n = gait_len(g);
        size_t before;
        gait_name(g, gi.name);
        for (k = 0; k < n && k < sizeof gi.states.bytes; k++) gi.states.bytes[k] = gait_state(g, k);
        gi.states.size = k;
        if (!pb_encode_tag_for_field(s, field) || !pb_encode_varint(s, gait_entry_size(g) - 2)) return false;
        before = s->bytes_written;
        if (!pb_encode(s, terresoro_GaitInfo_fields, &gi)) return false;
        if (s->bytes_written - before != gait_entry_size(g) - 2) return false; /* never: sizes agree */
    }
    return true;
}

bool report_info(const fw_hal_t *hal, uint8_t *buf, size_t cap, uint32_t seq, const report_info_t *info)
{
    terresoro_Info m = terresoro_Info_init_zero;
    /* Everything of Info but its gaits, at most: strings with tags and lengths, 6 varints and
     * the fixed32 with their tags, the Envelope around it. */
    size_t room = cap - 2 - (ENVELOPE_OVERHEAD + 1 + 2 + sizeof m.firmware_version + 2 + sizeof m.board
                             + 5 + 6 * (1 + 5));
    uint8_t fit = 0;
    while (fit < gait_count()) {
        size_t need = gait_entry_size(fit);
        if (need > room) break;
        room -= need;
        fit++;
    }
    strncpy(m.firmware_version, TSR_VERSION, sizeof m.firmware_version - 1);
    m.library_hash = gait_library_hash();
    m.transition_ms = info->transition_ms;
    m.max_steps = TSR_MAX_STEPS;
    m.max_states = TSR_MAX_STATES;
    m.max_frame = FRAME_MAX_MESSAGE;
    m.watchdog_ms = info->watchdog_ms;
    m.gaits.funcs.encode = encode_gaits;
    m.gaits.arg = &fit;
    strncpy(m.board, TSR_BOARD_NAME, sizeof m.board - 1);
    m.clock_speed = info->clock_speed;
    return send_envelope(hal, buf, cap, seq, terresoro_Envelope_info_tag, terresoro_Info_fields, &m);
}

bool report_status(const fw_hal_t *hal, uint8_t *buf, size_t cap, uint32_t seq, const exec_t *e,
                   const fw_counters_t *counters, uint32_t now)
{
    terresoro_Status m = terresoro_Status_init_zero;
    m.time_ms = now;
    m.run = (terresoro_RunState)e->run;
    m.plan_id = e->plan_id;
    m.step_index = e->step_index;
    m.cycle_index = e->cycle_index;
    m.state = e->state;
    m.queued = exec_queued(e);
    m.frames_ok = counters->frames_ok;
    m.frames_bad_crc = counters->frames_bad_crc;
    m.frames_undecodable = counters->frames_undecodable;
    m.frames_too_long = counters->frames_too_long;
    m.stack_free = hal->stack_free ? hal->stack_free(hal->ctx) : 0;
    return send_envelope(hal, buf, cap, seq, terresoro_Envelope_status_tag, terresoro_Status_fields, &m);
}
