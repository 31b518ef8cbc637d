#include "firmware.h"
#include <string.h>
#include "cobs.h"
#include "crc16.h"
#include "gaits.h"
#include "pb_decode.h"
#include "pb_encode.h"
#include "terresoro.pb.h"

/* ---- sending ---------------------------------------------------------------------------- */

static void hal_sink(void *ctx, const uint8_t *data, size_t len)
{
    const fw_hal_t *hal = (const fw_hal_t *)ctx;
    hal->write(hal->ctx, data, len);
}

/* Frame msg[0..len) (there must be 2 spare bytes after it for the CRC) and write it out. */
static void send_frame(fw_t *fw, uint8_t *msg, size_t len)
{
    static const uint8_t zero = 0;
    uint16_t crc = crc16_ccitt_false(msg, len);
    msg[len] = (uint8_t)(crc & 0xFF);
    msg[len + 1] = (uint8_t)(crc >> 8);
    cobs_encode_to(msg, len + 2, hal_sink, (void *)fw->hal);
    fw->hal->write(fw->hal->ctx, &zero, 1);
}

static void send_envelope(fw_t *fw, const terresoro_Envelope *env, uint8_t *buf, size_t cap)
{
    pb_ostream_t os = pb_ostream_from_buffer(buf, cap - 2);
    if (pb_encode(&os, terresoro_Envelope_fields, env)) send_frame(fw, buf, os.bytes_written);
}

static void on_exec_event(void *ctx, const exec_event_t *ev)
{
    fw_t *fw = (fw_t *)ctx;
    uint8_t buf[terresoro_Event_size + 8];
    terresoro_Envelope env = terresoro_Envelope_init_zero;
    env.which_body = terresoro_Envelope_event_tag;
    env.body.event.kind = (terresoro_EventKind)ev->kind;
    env.body.event.time_ms = ev->time_ms;
    env.body.event.plan_id = ev->plan_id;
    env.body.event.step_index = ev->step_index;
    env.body.event.cycle_index = ev->cycle_index;
    env.body.event.state = ev->state;
    env.body.event.reason = (terresoro_StopReason)ev->reason;
    send_envelope(fw, &env, buf, sizeof buf);
}

static void load_gait_info(uint8_t g, terresoro_GaitInfo *gi)
{
    uint8_t k;
    memset(gi, 0, sizeof *gi);
    gait_name(g, gi->name);
    gi->states.size = gait_len(g);
    for (k = 0; k < gi->states.size; k++) gi->states.bytes[k] = gait_state(g, k);
}

/* How many gaits Info can list without overflowing the reply buffer (the library hash still
 * covers them all). Decided before encoding: nanopb sizes a submessage in a first pass and
 * the second pass must produce the same bytes. */
static uint8_t gaits_that_fit(void)
{
    /* everything in Info but the gaits, plus envelope, CRC and margin */
    size_t used = 2 + 6 + 80 + 8; /* Info without gaits: at most ~72 bytes */
    uint8_t g;
    for (g = 0; g < gait_count(); g++) {
        terresoro_GaitInfo gi;
        size_t size = 0;
        load_gait_info(g, &gi);
        pb_get_encoded_size(&size, terresoro_GaitInfo_fields, &gi);
        if (used + size + 2 > TSR_RX_BUF) break;
        used += size + 2;
    }
    return g;
}

/* Info.gaits, encoded straight from the flash table. */
static bool encode_gaits(pb_ostream_t *stream, const pb_field_t *field, void *const *arg)
{
    uint8_t g, n = (uint8_t)(uintptr_t)*arg;
    for (g = 0; g < n; g++) {
        terresoro_GaitInfo gi;
        load_gait_info(g, &gi);
        if (!pb_encode_tag_for_field(stream, field)) return false;
        if (!pb_encode_submessage(stream, terresoro_GaitInfo_fields, &gi)) return false;
    }
    return true;
}

static void fill_info(fw_t *fw, terresoro_Info *info)
{
    strncpy(info->firmware_version, TSR_VERSION, sizeof info->firmware_version - 1);
    info->library_hash = gait_library_hash();
    info->transition_ms = fw->exec.transition_ms;
    info->max_steps = TSR_MAX_STEPS;
    info->max_states = TSR_MAX_STATES;
    info->max_frame = FW_MAX_PAYLOAD;
    info->watchdog_ms = fw->watchdog_ms;
    info->gaits.funcs.encode = encode_gaits;
    info->gaits.arg = (void *)(uintptr_t)gaits_that_fit();
    strncpy(info->board, TSR_BOARD_NAME, sizeof info->board - 1);
    info->clock_speed = fw->clock_speed;
}

static void fill_status(fw_t *fw, terresoro_Status *st)
{
    const exec_t *e = &fw->exec;
    st->time_ms = fw->hal->millis(fw->hal->ctx);
    st->run = (terresoro_RunState)e->run;
    st->plan_id = e->plan_id;
    st->step_index = e->step_index;
    st->cycle_index = e->cycle_index;
    st->state = e->state;
    st->queued = exec_queued(e);
    st->frames_ok = fw->counters.frames_ok;
    st->frames_bad_crc = fw->counters.frames_bad_crc;
    st->frames_undecodable = fw->counters.frames_undecodable;
    st->frames_too_long = fw->counters.frames_too_long;
    st->stack_free = fw->hal->stack_free ? fw->hal->stack_free(fw->hal->ctx) : 0;
}

/* Replies are encoded into the receive buffer: the command in it has been fully read. */
static void send_reply(fw_t *fw, uint32_t seq, uint8_t tag, uint8_t error, uint32_t detail)
{
    terresoro_Envelope env = terresoro_Envelope_init_zero;
    env.seq = seq;
    env.which_body = tag;
    if (tag == terresoro_Envelope_nack_tag) {
        env.body.nack.error = (terresoro_Error)error;
        env.body.nack.detail = detail;
    } else if (tag == terresoro_Envelope_info_tag) {
        fill_info(fw, &env.body.info);
    } else if (tag == terresoro_Envelope_status_tag) {
        fill_status(fw, &env.body.status);
    }
    send_envelope(fw, &env, fw->rx, sizeof fw->rx);
}

static void send_nack0(fw_t *fw, uint8_t error, uint32_t detail)
{
    send_reply(fw, 0, terresoro_Envelope_nack_tag, error, detail);
}

/* ---- decoding callbacks: straight into the staging area --------------------------------- */

static void stage_fail(fw_t *fw, uint8_t error, uint32_t detail)
{
    if (fw->stage_error) return; /* report the first problem */
    fw->stage_error = error;
    fw->stage_detail = detail;
}

/* Step.gait: at most GAIT_NAME_MAX characters are kept; a longer name cannot be in the
 * library, so it is read past and reported as an unknown gait rather than as undecodable. */
static bool decode_gait_name(pb_istream_t *stream, const pb_field_t *field, void **arg)
{
    char *name = (char *)*arg;
    size_t n = stream->bytes_left;
    (void)field;
    if (n > GAIT_NAME_MAX) {
        name[0] = '\x01'; /* matches no gait: names are printable */
        name[1] = 0;
        return pb_read(stream, NULL, n);
    }
    if (!pb_read(stream, (pb_byte_t *)name, n)) return false;
    name[n] = 0;
    return true;
}

static bool decode_step(pb_istream_t *stream, const pb_field_t *field, void **arg)
{
    fw_t *fw = (fw_t *)*arg;
    terresoro_Step step = terresoro_Step_init_zero;
    char name[GAIT_NAME_MAX + 1];
    uint16_t index = fw->stage_n;
    int g;
    (void)field;
    name[0] = 0;
    step.gait.funcs.decode = decode_gait_name;
    step.gait.arg = name;
    if (!pb_decode(stream, terresoro_Step_fields, &step)) return false;
    if (index >= TSR_MAX_STEPS) {
        stage_fail(fw, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_MAX_STEPS);
        return true;
    }
    fw->stage_n++;
    g = gait_find(name);
    if (g < 0) stage_fail(fw, terresoro_Error_ERROR_UNKNOWN_GAIT, index);
    else if (step.cycles == 0 || step.cycles > 0xFFFF)
        stage_fail(fw, terresoro_Error_ERROR_INVALID_CYCLES, index);
    else {
        fw->stage.steps[index].gait = (uint8_t)g;
        fw->stage.steps[index].cycles = (uint16_t)step.cycles;
    }
    return true;
}

static bool decode_states(pb_istream_t *stream, const pb_field_t *field, void **arg)
{
    fw_t *fw = (fw_t *)*arg;
    (void)field;
    /* bytes fields arrive in one call; read them in small pieces to keep the stack small */
    while (stream->bytes_left) {
        uint8_t chunk[16];
        size_t i, n = stream->bytes_left < sizeof chunk ? stream->bytes_left : sizeof chunk;
        if (!pb_read(stream, chunk, n)) return false;
        for (i = 0; i < n; i++) {
            uint16_t index = fw->stage_n;
            if (index >= TSR_CHUNK_STATES) {
                stage_fail(fw, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_CHUNK_STATES);
                continue;
            }
            if (chunk[i] > 15) stage_fail(fw, terresoro_Error_ERROR_INVALID_STATE, index);
            fw->stage.states[index] = chunk[i];
            fw->stage_n++;
        }
    }
    return true;
}

/* Called by nanopb before a oneof member is decoded: install the inner callbacks. */
static bool install_callbacks(pb_istream_t *stream, const pb_field_t *field, void **arg)
{
    fw_t *fw = (fw_t *)*arg;
    (void)stream;
    fw->stage_n = 0;
    fw->stage_error = 0;
    fw->stage_detail = 0;
    if (field->tag == terresoro_Envelope_plan_tag) {
        terresoro_Plan *p = (terresoro_Plan *)field->pData;
        p->steps.funcs.decode = decode_step;
        p->steps.arg = fw;
    } else if (field->tag == terresoro_Envelope_states_tag) {
        terresoro_StateSequence *s = (terresoro_StateSequence *)field->pData;
        s->states.funcs.decode = decode_states;
        s->states.arg = fw;
    }
    return true;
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

/* Plan or StateSequence: everything validated before anything changes. */
static void run_command(fw_t *fw, uint32_t seq, uint8_t is_states, uint32_t plan_id, uint32_t mode)
{
    uint32_t detail = 0;
    uint8_t err;
    if (fw->stage_error) {
        reply(fw, seq, terresoro_Envelope_nack_tag, fw->stage_error, fw->stage_detail);
        return;
    }
    err = mode > MODE_APPEND ? (uint8_t)EXEC_BAD_MODE
                             : exec_check(&fw->exec, is_states, plan_id, (uint8_t)mode, fw->stage_n, &detail);
    if (err) {
        reply(fw, seq, terresoro_Envelope_nack_tag, err, detail);
        return;
    }
    /* The Ack goes out before the events the new plan causes (STOPPED, STATE_ENTERED). The
     * staging area is separate from the receive buffer the Ack is encoded into. */
    reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
    exec_commit(&fw->exec, is_states, plan_id, (uint8_t)mode, fw->stage.steps, fw->stage.states,
                fw->stage_n, now_ms(fw));
}

static void handle_frame(fw_t *fw, uint8_t *buf, size_t n)
{
    terresoro_Envelope env = terresoro_Envelope_init_zero;
    pb_istream_t is;
    uint16_t crc;
    uint32_t seq;

    if (n < 2) {
        fw->counters.frames_bad_crc++;
        send_nack0(fw, terresoro_Error_ERROR_BAD_CRC, 0);
        return;
    }
    crc = (uint16_t)(buf[n - 2] | (buf[n - 1] << 8));
    if (crc != crc16_ccitt_false(buf, n - 2)) {
        fw->counters.frames_bad_crc++;
        send_nack0(fw, terresoro_Error_ERROR_BAD_CRC, 0);
        return;
    }
    fw->last_host_ms = now_ms(fw); /* any valid frame feeds the watchdog */

    env.cb_body.funcs.decode = install_callbacks;
    env.cb_body.arg = fw;
    fw->stage_n = 0;
    fw->stage_error = 0;
    is = pb_istream_from_buffer(buf, n - 2);
    if (!pb_decode(&is, terresoro_Envelope_fields, &env)) {
        fw->counters.frames_undecodable++;
        send_nack0(fw, terresoro_Error_ERROR_UNDECODABLE, 0);
        return;
    }
    fw->counters.frames_ok++;
    seq = env.seq;
    if (seq == 0 || env.which_body < terresoro_Envelope_hello_tag ||
        env.which_body > terresoro_Envelope_get_status_tag) {
        send_reply(fw, seq, terresoro_Envelope_nack_tag, terresoro_Error_ERROR_NOT_A_COMMAND, 0);
        return;
    }
    if (seq == fw->last_seq) {
        /* A resend of the command just executed (its reply was lost): answer again, do not
         * execute again. */
        send_reply(fw, seq, fw->last_reply, fw->last_error, fw->last_detail);
        return;
    }
    switch (env.which_body) {
    case terresoro_Envelope_hello_tag:
        reply(fw, seq, terresoro_Envelope_info_tag, 0, 0);
        break;
    case terresoro_Envelope_get_status_tag:
        reply(fw, seq, terresoro_Envelope_status_tag, 0, 0);
        break;
    case terresoro_Envelope_ping_tag:
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        break;
    case terresoro_Envelope_configure_tag:
        fw->watchdog_ms = env.body.configure.watchdog_ms;
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        break;
    case terresoro_Envelope_stop_tag:
        reply(fw, seq, terresoro_Envelope_ack_tag, 0, 0);
        exec_stop(&fw->exec, STOPR_HOST, now_ms(fw));
        break;
    case terresoro_Envelope_plan_tag:
        run_command(fw, seq, 0, env.body.plan.plan_id, (uint32_t)env.body.plan.mode);
        break;
    case terresoro_Envelope_states_tag:
        run_command(fw, seq, 1, env.body.states.plan_id, (uint32_t)env.body.states.mode);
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
    memset(fw, 0, sizeof *fw);
    fw->hal = hal;
    fw->clock_speed = clock_speed;
    fw->watchdog_ms = TSR_WATCHDOG_MS;
    fw->last_host_ms = now;
    exec_init(&fw->exec, hal, on_exec_event, fw, now);
    {
        exec_event_t ev;
        memset(&ev, 0, sizeof ev);
        ev.kind = EV_BOOT;
        ev.time_ms = now;
        on_exec_event(fw, &ev);
    }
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
    /* Tools and tests only: builds the same bytes send_frame writes. */
    uint8_t tmp[TSR_RX_BUF + 2];
    uint16_t crc;
    size_t n;
    if (len + 2 > sizeof tmp) return 0;
    memcpy(tmp, msg, len);
    crc = crc16_ccitt_false(msg, len);
    tmp[len] = (uint8_t)(crc & 0xFF);
    tmp[len + 1] = (uint8_t)(crc >> 8);
    n = cobs_encode(tmp, len + 2, out, cap);
    if (n == 0 || n + 1 > cap) return 0;
    out[n] = 0;
    return n + 1;
}
