#include "firmware.h"
#include <string.h>
#include "command.h"
#include "terresoro.pb.h"

/* An enum value copied from the proto equals the generated one. */
#define SAME_VALUE(copy, proto) _Static_assert((int)(copy) == (int)(proto), #copy " != " #proto)

/* The copies of the proto's enums the executor uses (the rest: report.c). */
SAME_VALUE(MODE_REPLACE_NOW, terresoro_Replace_REPLACE_NOW);
SAME_VALUE(MODE_REPLACE_AFTER_CYCLE, terresoro_Replace_REPLACE_AFTER_CYCLE);
SAME_VALUE(MODE_REPLACE_AFTER_STEP, terresoro_Replace_REPLACE_AFTER_STEP);
SAME_VALUE(MODE_APPEND, terresoro_Replace_APPEND);
SAME_VALUE(_terresoro_Replace_MAX, terresoro_Replace_APPEND);
SAME_VALUE(EXEC_PLAN_TOO_LONG, terresoro_Error_ERROR_PLAN_TOO_LONG);
SAME_VALUE(EXEC_QUEUE_FULL, terresoro_Error_ERROR_QUEUE_FULL);
SAME_VALUE(EXEC_BAD_MODE, terresoro_Error_ERROR_BAD_MODE);
_Static_assert(TSR_CHUNK_STATES <= TSR_MAX_STATES, "a StateSequence chunk fits the state buffer");

/* Longest watchdog the clock arithmetic (int32 differences) can time: about 24.8 days. A
 * larger watchdog_ms is reported as set but times this long. */
#define WATCHDOG_MAX_MS 0x7FFFFFFEu

static uint32_t now_ms(const fw_t *fw) { return fw->hal->millis(fw->hal->ctx); }

/* Something that cannot happen did (a reply that does not fit its buffer, a queue refusing
 * what exec_check accepted): count it and stop the robot rather than run half a command. */
static void fault(fw_t *fw)
{
    fw->faults++;
    exec_stop(&fw->exec, STOPR_HOST, now_ms(fw));
}

static void on_exec_event(void *ctx, const exec_event_t *ev)
{
    fw_t *fw = (fw_t *)ctx;
    if (!report_event(fw->hal, ev)) fw->faults++;
}

/* ---- replies --------------------------------------------------------------------------------- */

static void send_reply(fw_t *fw, uint32_t seq, uint8_t tag, const fw_error_t *err)
{
    bool sent;
    if (tag == terresoro_Envelope_info_tag) {
        report_info_t info;
        info.transition_ms = fw->exec.transition_ms;
        info.watchdog_ms = fw->watchdog_ms;
        info.clock_speed = fw->clock_speed;
        /* Info and Status are built in the receive buffer: their command has been read. */
        sent = report_info(fw->hal, fw->rx.buf, sizeof fw->rx.buf, seq, &info);
    } else if (tag == terresoro_Envelope_status_tag) {
        sent = report_status(fw->hal, fw->rx.buf, sizeof fw->rx.buf, seq, &fw->exec, &fw->counters,
                             fw->frame_ms);
    } else {
        sent = report_ack(fw->hal, seq, tag == terresoro_Envelope_nack_tag ? err->code : 0,
                          err->detail);
    }
    if (!sent) fault(fw);
}

/* Answer a command and remember the answer, for a resend of the same bytes. */
static void answer(fw_t *fw, const command_t *cmd, uint16_t crc, uint8_t tag, const fw_error_t *err)
{
    fw->last_seq = cmd->seq;
    fw->last_crc = crc;
    fw->last_reply = tag;
    fw->last_error = *err;
    send_reply(fw, cmd->seq, tag, err);
}

static void nack0(fw_t *fw, const fw_error_t *err)
{
    send_reply(fw, 0, terresoro_Envelope_nack_tag, err);
}

/* ---- commands ------------------------------------------------------------------------------- */

static bool is_host_command(uint8_t body)
{
    return body >= terresoro_Envelope_hello_tag && body <= terresoro_Envelope_get_status_tag;
}

/* Plan or StateSequence, decoded and validated: check it against what runs, answer, commit. */
static void run_command(fw_t *fw, const frame_t *f, const command_t *cmd)
{
    uint8_t is_states = cmd->body == terresoro_Envelope_states_tag;
    fw_error_t err = {0, 0};
    if (!exec_check(&fw->exec, is_states, cmd->plan_id, cmd->mode, cmd->count, &err)) {
        answer(fw, cmd, f->crc, terresoro_Envelope_nack_tag, &err);
        return;
    }
    /* The Ack goes out before the events the new plan causes (STOPPED, STATE_ENTERED). */
    answer(fw, cmd, f->crc, terresoro_Envelope_ack_tag, &err);
    exec_begin(&fw->exec, is_states, cmd->plan_id, (uint8_t)cmd->mode, now_ms(fw));
    if (!command_commit(f->msg, f->len, cmd, &fw->exec, &err)) {
        fault(fw);
        return;
    }
    exec_end(&fw->exec, now_ms(fw));
}

static void dispatch(fw_t *fw, const frame_t *f, const command_t *cmd)
{
    static const fw_error_t none = {0, 0};
    switch (cmd->body) {
    case terresoro_Envelope_hello_tag:
        answer(fw, cmd, f->crc, terresoro_Envelope_info_tag, &none);
        break;
    case terresoro_Envelope_get_status_tag:
        answer(fw, cmd, f->crc, terresoro_Envelope_status_tag, &none);
        break;
    case terresoro_Envelope_ping_tag:
        answer(fw, cmd, f->crc, terresoro_Envelope_ack_tag, &none);
        break;
    case terresoro_Envelope_configure_tag:
        fw->watchdog_ms = cmd->watchdog_ms;
        answer(fw, cmd, f->crc, terresoro_Envelope_ack_tag, &none);
        break;
    case terresoro_Envelope_stop_tag:
        answer(fw, cmd, f->crc, terresoro_Envelope_ack_tag, &none);
        exec_stop(&fw->exec, STOPR_HOST, fw->frame_ms);
        break;
    case terresoro_Envelope_plan_tag:
    case terresoro_Envelope_states_tag:
        run_command(fw, f, cmd);
        break;
    }
}

/* One frame closed on the line: read it, count it once, answer it once. */
static void on_frame(fw_t *fw)
{
    frame_t f;
    command_t cmd;
    fw_error_t err = {0, 0};
    /* One clock reading per frame: the watchdog's t_last, Status.time_ms and a Stop's moment
     * are the same value, as docs/protocol.md says. */
    fw->frame_ms = now_ms(fw);
    if (!frame_open(&fw->rx, &f, &err)) {
        if (err.code == terresoro_Error_ERROR_FRAME_TOO_LONG) fw->counters.frames_too_long++;
        else if (err.code == terresoro_Error_ERROR_UNDECODABLE) fw->counters.frames_undecodable++;
        else fw->counters.frames_bad_crc++;
        nack0(fw, &err);
        return;
    }
    fw->last_host_ms = fw->frame_ms; /* any CRC-valid frame feeds the watchdog */
    if (!command_decode(f.msg, f.len, &cmd, &err) && err.code == terresoro_Error_ERROR_UNDECODABLE) {
        fw->counters.frames_undecodable++;
        nack0(fw, &err);
        return;
    }
    fw->counters.frames_ok++;
    if (cmd.seq == 0 || !is_host_command(cmd.body)) {
        fw_error_t not_a_command = {terresoro_Error_ERROR_NOT_A_COMMAND, 0};
        send_reply(fw, cmd.seq, terresoro_Envelope_nack_tag, &not_a_command);
        return;
    }
    if (cmd.seq == fw->last_seq && f.crc == fw->last_crc) {
        /* A resend of the command just answered (its reply was lost): answer again, do not
         * execute again. Same seq with other bytes (a host that restarted its count) is a
         * new command. */
        send_reply(fw, cmd.seq, fw->last_reply, &fw->last_error);
        return;
    }
    if (err.code) {
        answer(fw, &cmd, f.crc, terresoro_Envelope_nack_tag, &err); /* a content problem */
        return;
    }
    dispatch(fw, &f, &cmd);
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
    frame_rx_init(&fw->rx);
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
    for (i = 0; i < len; i++)
        if (frame_rx_byte(&fw->rx, data[i])) on_frame(fw);
}

/* The watchdog fires at a moment of its own, like every other event: 1 ms after the host has
 * been silent for watchdog_ms, while a plan runs. False when it cannot fire. */
static bool watchdog_fire(const fw_t *fw, uint32_t *fire)
{
    uint32_t wd;
    if (!fw->watchdog_ms || fw->exec.run == RUN_KIND_IDLE) return false;
    wd = fw->watchdog_ms < WATCHDOG_MAX_MS ? fw->watchdog_ms : WATCHDOG_MAX_MS;
    *fire = fw->last_host_ms + wd + 1;
    return true;
}

bool fw_next_deadline(const fw_t *fw, uint32_t *t)
{
    uint32_t fire;
    bool any = exec_next_deadline(&fw->exec, t);
    if (watchdog_fire(fw, &fire) && (!any || (int32_t)(fire - *t) < 0)) {
        *t = fire;
        any = true;
    }
    return any;
}

void fw_poll(fw_t *fw)
{
    uint32_t now = now_ms(fw);
    uint32_t fire;
    if (watchdog_fire(fw, &fire)) {
        /* What was due before the watchdog fires runs first; nothing scheduled after it does. */
        if ((int32_t)(now - fire) >= 0) {
            exec_poll(&fw->exec, fire);
            if (fw->exec.run != RUN_KIND_IDLE) exec_stop(&fw->exec, STOPR_WATCHDOG, fire);
        }
    }
    exec_poll(&fw->exec, now);
}
