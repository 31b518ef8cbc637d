#include "firmware.h"
#include <string.h>
#include "cobs.h"
#include "crc16.h"
#include "gaits.h"
#include "pbreader.h"
#include "pbwriter.h"
#include "terresoro.pb.h"

/* Messages are read by pbreader and written by pbwriter (see their headers for why not nanopb's
 * runtime); the field numbers and enums are nanopb's generated terresoro.pb.h.
 *
 * Outgoing messages are small except Info and Status; those are built in the receive buffer
 * (the command that asked for them has been read completely). Everything else is built on the
 * stack in a buffer of this size. */
#define SMALL_MSG 48

/* ---- sending ---------------------------------------------------------------------------- */

static void hal_sink(void *ctx, const uint8_t *data, size_t len)
{
    const fw_hal_t *hal = (const fw_hal_t *)ctx;
    hal->write(hal->ctx, data, len);
}

/* Frame w's message (the buffer has 2 spare bytes after cap for the CRC) and write it out. */
static void send_frame(fw_t *fw, pbw_t *w)
{
    static const uint8_t zero = 0;
    uint16_t crc;
    if (w->overflow) return; /* never send a truncated message */
    crc = crc16_ccitt_false(w->buf, w->len);
    w->buf[w->len] = (uint8_t)(crc & 0xFF);
    w->buf[w->len + 1] = (uint8_t)(crc >> 8);
    cobs_encode_to(w->buf, w->len + 2, hal_sink, (void *)fw->hal);
    fw->hal->write(fw->hal->ctx, &zero, 1);
}

static void on_exec_event(void *ctx, const exec_event_t *ev)
{
    fw_t *fw = (fw_t *)ctx;
    uint8_t buf[SMALL_MSG + 2];
    pbw_t w;
    size_t m;
    pbw_init(&w, buf, SMALL_MSG);
    m = pbw_begin(&w, terresoro_Envelope_event_tag);
    pbw_uint32(&w, terresoro_Event_kind_tag, ev->kind);
    pbw_uint32(&w, terresoro_Event_time_ms_tag, ev->time_ms);
    pbw_uint32(&w, terresoro_Event_plan_id_tag, ev->plan_id);
    pbw_uint32(&w, terresoro_Event_step_index_tag, ev->step_index);
    pbw_uint32(&w, terresoro_Event_cycle_index_tag, ev->cycle_index);
    pbw_uint32(&w, terresoro_Event_state_tag, ev->state);
    pbw_uint32(&w, terresoro_Event_reason_tag, ev->reason);
    pbw_end(&w, m);
    send_frame(fw, &w);
}

/* Info.gaits straight from the flash table; gaits that would not fit in the reply buffer are
 * left out (the library hash still covers them all, so a host notices). */
static void write_gaits(pbw_t *w)
{
    uint8_t g, k;
    for (g = 0; g < gait_count(); g++) {
        char name[GAIT_NAME_MAX + 1];
        uint8_t states[GAIT_STATES_MAX];
        uint8_t n = gait_len(g);
        size_t m;
        /* room for this gait and for the fields after it (board, clock_speed) */
        if (w->len + 2 + 2 + GAIT_NAME_MAX + 2 + n + 24 > w->cap) break;
        gait_name(g, name);
        for (k = 0; k < n && k < GAIT_STATES_MAX; k++) states[k] = gait_state(g, k);
        m = pbw_begin(w, terresoro_Info_gaits_tag);
        pbw_string(w, terresoro_GaitInfo_name_tag, name);
        pbw_bytes(w, terresoro_GaitInfo_states_tag, states, k);
        pbw_end(w, m);
    }
}

static void write_info(fw_t *fw, pbw_t *w)
{
    size_t m = pbw_begin(w, terresoro_Envelope_info_tag);
    pbw_string(w, terresoro_Info_firmware_version_tag, TSR_VERSION);
    pbw_fixed32(w, terresoro_Info_library_hash_tag, gait_library_hash());
    pbw_uint32(w, terresoro_Info_transition_ms_tag, fw->exec.transition_ms);
    pbw_uint32(w, terresoro_Info_max_steps_tag, TSR_MAX_STEPS);
    pbw_uint32(w, terresoro_Info_max_states_tag, TSR_MAX_STATES);
    pbw_uint32(w, terresoro_Info_max_frame_tag, FW_MAX_PAYLOAD);
    pbw_uint32(w, terresoro_Info_watchdog_ms_tag, fw->watchdog_ms);
    write_gaits(w);
    pbw_string(w, terresoro_Info_board_tag, TSR_BOARD_NAME);
    pbw_uint32(w, terresoro_Info_clock_speed_tag, fw->clock_speed);
    pbw_end(w, m);
}

static void write_status(fw_t *fw, pbw_t *w)
{
    const exec_t *e = &fw->exec;
    size_t m = pbw_begin(w, terresoro_Envelope_status_tag);
    pbw_uint32(w, terresoro_Status_time_ms_tag, fw->hal->millis(fw->hal->ctx));
    pbw_uint32(w, terresoro_Status_run_tag, e->run);
    pbw_uint32(w, terresoro_Status_plan_id_tag, e->plan_id);
    pbw_uint32(w, terresoro_Status_step_index_tag, e->step_index);
    pbw_uint32(w, terresoro_Status_cycle_index_tag, e->cycle_index);
    pbw_uint32(w, terresoro_Status_state_tag, e->state);
    pbw_uint32(w, terresoro_Status_queued_tag, exec_queued(e));
    pbw_uint32(w, terresoro_Status_frames_ok_tag, fw->counters.frames_ok);
    pbw_uint32(w, terresoro_Status_frames_bad_crc_tag, fw->counters.frames_bad_crc);
    pbw_uint32(w, terresoro_Status_frames_undecodable_tag, fw->counters.frames_undecodable);
    pbw_uint32(w, terresoro_Status_frames_too_long_tag, fw->counters.frames_too_long);
    pbw_uint32(w, terresoro_Status_stack_free_tag,
               fw->hal->stack_free ? fw->hal->stack_free(fw->hal->ctx) : 0);
    pbw_end(w, m);
}

static void send_reply(fw_t *fw, uint32_t seq, uint8_t tag, uint8_t error, uint32_t detail)
{
    uint8_t small[SMALL_MSG + 2];
    pbw_t w;
    size_t m;
    if (tag == terresoro_Envelope_info_tag || tag == terresoro_Envelope_status_tag)
        pbw_init(&w, fw->rx, sizeof fw->rx - 2);
    else
        pbw_init(&w, small, SMALL_MSG); /* keeps the command in fw->rx for its second pass */
    pbw_uint32(&w, terresoro_Envelope_seq_tag, seq);
    if (tag == terresoro_Envelope_info_tag) {
        write_info(fw, &w);
    } else if (tag == terresoro_Envelope_status_tag) {
        write_status(fw, &w);
    } else {
        m = pbw_begin(&w, tag);
        if (tag == terresoro_Envelope_nack_tag) {
            pbw_uint32(&w, terresoro_Nack_error_tag, error);
            pbw_uint32(&w, terresoro_Nack_detail_tag, detail);
        }
        pbw_end(&w, m);
    }
    send_frame(fw, &w);
}

static void send_nack0(fw_t *fw, uint8_t error, uint32_t detail)
{
    send_reply(fw, 0, terresoro_Envelope_nack_tag, error, detail);
}

/* ---- decoding ----------------------------------------------------------------------------------
 * A Plan or StateSequence is read twice from the receive buffer: the first pass validates and
 * counts (nothing changes), the second, run only once the command is accepted, feeds the
 * executor's queue directly. No staging copy is kept. */

#define UNDECODABLE 0xFF /* check_error value: malformed protobuf */

static void check_fail(fw_t *fw, uint8_t error, uint32_t detail)
{
    /* Report the first problem, except that a malformed message is always reported as such:
     * nothing in it, not even an earlier error's index, can be trusted then. */
    if (fw->check_error && error != UNDECODABLE) return;
    fw->check_error = error;
    fw->check_detail = detail;
}

/* A known field must come with its schema's wire type; anything else is malformed. */
static int want(const pbr_field_t *f, uint8_t wire_type) { return f->wire_type == wire_type; }

static void read_step(fw_t *fw, pbr_t r)
{
    pbr_field_t f;
    char name[GAIT_NAME_MAX + 1];
    uint32_t cycles = 0;
    uint16_t index = fw->check_n++;
    int k, g;
    name[0] = 0;
    while ((k = pbr_next(&r, &f)) > 0) {
        if (f.field == terresoro_Step_gait_tag) {
            size_t n;
            if (!want(&f, 2)) break;
            n = (size_t)(f.sub.end - f.sub.p);
            if (n > GAIT_NAME_MAX) {
                name[0] = '\x01'; /* cannot be a library name: reported as an unknown gait */
                n = 1;
            } else {
                memcpy(name, f.sub.p, n);
            }
            name[n] = 0;
        } else if (f.field == terresoro_Step_cycles_tag) {
            if (!want(&f, 0)) break;
            cycles = f.value;
        }
    }
    if (k != 0) { check_fail(fw, UNDECODABLE, 0); return; }
    if (index >= TSR_MAX_STEPS) { check_fail(fw, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_MAX_STEPS); return; }
    g = gait_find(name);
    if (g < 0) check_fail(fw, terresoro_Error_ERROR_UNKNOWN_GAIT, index);
    else if (cycles == 0 || cycles > 0xFFFF) check_fail(fw, terresoro_Error_ERROR_INVALID_CYCLES, index);
    else if (fw->committing) exec_push_step(&fw->exec, (uint8_t)g, (uint16_t)cycles);
}

static void read_states(fw_t *fw, pbr_t r)
{
    for (; r.p < r.end; r.p++) {
        uint16_t index = fw->check_n++;
        if (index >= TSR_CHUNK_STATES) check_fail(fw, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_CHUNK_STATES);
        else if (*r.p > 15) check_fail(fw, terresoro_Error_ERROR_INVALID_STATE, index);
        else if (fw->committing) exec_push_state(&fw->exec, *r.p);
    }
}

/* Plan and StateSequence share their first two fields (plan_id = 1, mode = 2); field 3 is
 * the steps or the states. */
static void read_run(fw_t *fw, pbr_t r, uint8_t is_states, uint32_t *plan_id, uint32_t *mode)
{
    pbr_field_t f;
    int k;
    fw->check_n = 0;
    fw->check_error = 0;
    fw->check_detail = 0;
    *plan_id = 0;
    *mode = 0;
    while ((k = pbr_next(&r, &f)) > 0) {
        if (f.field == terresoro_Plan_plan_id_tag) {
            if (!want(&f, 0)) break;
            *plan_id = f.value;
        } else if (f.field == terresoro_Plan_mode_tag) {
            if (!want(&f, 0)) break;
            *mode = f.value;
        } else if (f.field == terresoro_Plan_steps_tag) {
            if (!want(&f, 2)) break;
            if (is_states) read_states(fw, f.sub);
            else read_step(fw, f.sub);
        }
    }
    if (k != 0) check_fail(fw, UNDECODABLE, 0);
}

typedef struct {
    uint32_t seq;
    uint32_t body;   /* field number of the oneof member, 0 if none */
    pbr_t msg;       /* its bytes */
} envelope_t;

static int read_envelope(const uint8_t *buf, size_t n, envelope_t *env)
{
    pbr_t r;
    pbr_field_t f;
    int k;
    pbr_init(&r, buf, n);
    env->seq = 0;
    env->body = 0;
    while ((k = pbr_next(&r, &f)) > 0) {
        if (f.field == terresoro_Envelope_seq_tag) {
            if (!want(&f, 0)) return 0;
            env->seq = f.value;
        } else if (f.field >= terresoro_Envelope_hello_tag && f.field <= terresoro_Envelope_status_tag) {
            if (!want(&f, 2) || !pbr_check(f.sub)) return 0;
            env->body = f.field; /* a oneof: the last member on the wire wins */
            env->msg = f.sub;
        }
    }
    return k == 0;
}

/* ---- commands ----------------------------------------------------------------------------- */

static uint32_t now_ms(const fw_t *fw) { return fw->hal->millis(fw->hal->ctx); }

static void reply(fw_t *fw, uint32_t seq, uint8_t tag, uint8_t error, uint32_t detail)
{
    fw->last_seq = seq;
    fw->last_reply = tag;
    fw->last_error = error;
    fw->last_detail = detail;
    send_reply(fw, seq, tag, error, detail);
}

/* Plan or StateSequence. */
static void run_command(fw_t *fw, const envelope_t *env, uint8_t is_states)
{
    uint32_t detail = 0, plan_id, mode;
    uint8_t err;
    read_run(fw, env->msg, is_states, &plan_id, &mode);
    if (fw->check_error == UNDECODABLE) {
        fw->counters.frames_undecodable++;
        fw->counters.frames_ok--; /* counted as read in handle_frame; it was not */
        send_nack0(fw, terresoro_Error_ERROR_UNDECODABLE, 0);
        return;
    }
    if (fw->check_error) {
        reply(fw, env->seq, terresoro_Envelope_nack_tag, fw->check_error, fw->check_detail);
        return;
    }
    err = mode > MODE_APPEND ? (uint8_t)EXEC_BAD_MODE
                             : exec_check(&fw->exec, is_states, plan_id, (uint8_t)mode, fw->check_n, &detail);
    if (err) {
        reply(fw, env->seq, terresoro_Envelope_nack_tag, err, detail);
        return;
    }
    /* The Ack goes out before the events the new plan causes (STOPPED, STATE_ENTERED). */
    reply(fw, env->seq, terresoro_Envelope_ack_tag, 0, 0);
    exec_begin(&fw->exec, is_states, plan_id, (uint8_t)mode, now_ms(fw));
    fw->committing = 1;
    read_run(fw, env->msg, is_states, &plan_id, &mode); /* the same bytes, now for real */
    fw->committing = 0;
    exec_end(&fw->exec, now_ms(fw));
}

static void handle_frame(fw_t *fw, uint8_t *buf, size_t n)
{
    envelope_t env;
    uint16_t crc;
    uint32_t seq;

    if (n < 2) {
        fw->counters.frames_bad_crc++;
        send_nack0(fw, terresoro_Error_ERROR_BAD_CRC, 0);
        return;
    }
    crc = (uint16_t)(buf[n - 2] | (buf[n - 1] << 8));
    n -= 2;
    if (crc != crc16_ccitt_false(buf, n)) {
        fw->counters.frames_bad_crc++;
        send_nack0(fw, terresoro_Error_ERROR_BAD_CRC, 0);
        return;
    }
    fw->last_host_ms = now_ms(fw); /* any valid frame feeds the watchdog */

    if (!read_envelope(buf, n, &env)) {
        fw->counters.frames_undecodable++;
        send_nack0(fw, terresoro_Error_ERROR_UNDECODABLE, 0);
        return;
    }
    fw->counters.frames_ok++;
    seq = env.seq;
    if (seq == 0 || env.body < terresoro_Envelope_hello_tag || env.body > terresoro_Envelope_get_status_tag) {
        send_reply(fw, seq, terresoro_Envelope_nack_tag, terresoro_Error_ERROR_NOT_A_COMMAND, 0);
        return;
    }
    if (seq == fw->last_seq && crc == fw->last_crc) {
        /* A resend of the command just answered (its reply was lost): answer again, do not
         * execute again. Same seq with other bytes (a host that restarted its count) is a
         * new command. */
        send_reply(fw, seq, fw->last_reply, fw->last_error, fw->last_detail);
        return;
    }
    fw->last_crc = crc;
    switch (env.body) {
    case terresoro_Envelope_hello_tag:
        reply(fw, seq, terresoro_Envelope_info_tag, 0, 0);
        break;
    case terresoro_Envelope_get_status_tag:
        reply(fw, seq, terresoro_Envelope_status_tag, 0, 0);
        break;
    case terresoro_Envelope_ping_tag:
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        break;
    case terresoro_Envelope_configure_tag: {
        pbr_field_t f;
        pbr_t r = env.msg;
        uint32_t wd = 0;
        while (pbr_next(&r, &f) > 0)
            if (f.field == terresoro_Configure_watchdog_ms_tag && f.wire_type == 0) wd = f.value;
        fw->watchdog_ms = wd;
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        break;
    }
    case terresoro_Envelope_stop_tag:
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        exec_stop(&fw->exec, STOPR_HOST, now_ms(fw));
        break;
    case terresoro_Envelope_plan_tag:
        run_command(fw, &env, 0);
        break;
    case terresoro_Envelope_states_tag:
        run_command(fw, &env, 1);
        break;
    }
}

static void end_of_frame(fw_t *fw)
{
    long n;
    if (fw->rx_overflow) {
        fw->counters.frames_too_long++;
        send_nack0(fw, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    } else if (fw->rx_len > 0) {
        n = cobs_decode_inplace(fw->rx, fw->rx_len);
        if (n < 0) {
            fw->counters.frames_undecodable++;
            send_nack0(fw, terresoro_Error_ERROR_UNDECODABLE, 0);
        } else {
            handle_frame(fw, fw->rx, (size_t)n);
        }
    } /* else: a lone 0x00 between frames, harmless */
    fw->rx_len = 0;
    fw->rx_overflow = 0;
}

/* ---- public --------------------------------------------------------------------------------- */

void fw_init(fw_t *fw, const fw_hal_t *hal, uint32_t clock_speed)
{
    uint32_t now = hal->millis(hal->ctx);
    exec_event_t boot;
    memset(fw, 0, sizeof *fw);
    fw->hal = hal;
    fw->clock_speed = clock_speed;
    fw->watchdog_ms = TSR_WATCHDOG_MS;
    fw->last_host_ms = now;
    exec_init(&fw->exec, hal, on_exec_event, fw, now); /* all limbs coast, idle */
    memset(&boot, 0, sizeof boot);
    boot.kind = EV_BOOT;
    boot.time_ms = now;
    on_exec_event(fw, &boot);
}

void fw_set_watchdog(fw_t *fw, uint32_t watchdog_ms) { fw->watchdog_ms = watchdog_ms; }

void fw_rx(fw_t *fw, const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; i++) {
        uint8_t b = data[i];
        if (b == 0) {
            end_of_frame(fw);
        } else if (fw->rx_len < TSR_RX_BUF) {
            fw->rx[fw->rx_len++] = b;
        } else {
            fw->rx_overflow = 1; /* drop the rest of this frame, up to its 0x00 */
        }
    }
}

void fw_poll(fw_t *fw)
{
    uint32_t now = now_ms(fw);
    exec_poll(&fw->exec, now);
    if (fw->watchdog_ms && fw->exec.run != RUN_KIND_IDLE &&
        (int32_t)(now - fw->last_host_ms) > (int32_t)fw->watchdog_ms) {
        exec_stop(&fw->exec, STOPR_WATCHDOG, now);
    }
}

size_t fw_frame(const uint8_t *msg, size_t len, uint8_t *out, size_t cap)
{
    /* Tools and tests only (the board never calls it, so its buffer costs no RAM there). */
    uint8_t tmp[TSR_RX_BUF + 2];
    uint16_t crc;
    size_t n;
    if (len > TSR_RX_BUF) return 0;
    if (len) memcpy(tmp, msg, len); /* an empty message may come with msg == NULL (UBSan) */
    crc = crc16_ccitt_false(msg, len);
    tmp[len] = (uint8_t)(crc & 0xFF);
    tmp[len + 1] = (uint8_t)(crc >> 8);
    n = cobs_encode(tmp, len + 2, out, cap);
    if (n == 0 || n + 1 > cap) return 0;
    out[n] = 0;
    return n + 1;
}
