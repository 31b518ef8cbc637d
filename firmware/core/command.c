#include "command.h"
#include <string.h>
#include "gaits.h"
#include "pb_decode.h"
#include "terresoro.pb.h"

/* Every struct is decoded with PB_DECODE_NOINIT: each is zeroed by its *_init_zero (proto3
 * defaults are all zero) and has its callbacks set before pb_decode, which then need not walk
 * the descriptor once more to set defaults (a walk of packed 32-bit descriptor words: slow on
 * an 8-bit AVR, and once per Step of a plan). */

/* What the callbacks share while one Envelope is decoded. */
typedef struct {
    const uint8_t *msg, *msg_end; /* the message's bytes: see length_delimited() */
    command_t *cmd;
    fw_error_t *content;          /* the first content problem of the current body */
    exec_t *commit;               /* NULL while checking; the queue to feed while committing */
    const command_t *checked;     /* while committing: what the checking pass found */
    const uint8_t *run;           /* the Plan / StateSequence member's bytes, NULL if none */
    size_t run_len;
    uint8_t items_seen;           /* occurrences of StateSequence.states so far */
    bool queue_refused;           /* committing: the executor refused an item */
} decoding_t;

/* nanopb hands a callback field that arrived with another wire type than length-delimited as a
 * copy of its raw value on the stack, a length-delimited one as a substream of the message
 * itself. Fields of a length-delimited schema type must come so, or the message is malformed
 * (as for every other known field, which pb_decode checks itself). */
static bool length_delimited(const decoding_t *d, const pb_istream_t *s)
{
    const uint8_t *p = (const uint8_t *)s->state;
    return p >= d->msg && p <= d->msg_end;
}

/* A content problem: the first one is kept and decoding goes on, so that a message malformed
 * further on is still reported as malformed (nothing in it can be trusted then). */
static void note(decoding_t *d, uint8_t code, uint32_t detail)
{
    (void)fw_fail(d->content, code, detail);
}

/* Whether the items being read are the ones to feed into the queue now: committing, and for
 * StateSequence.states (a singular bytes field: the last occurrence replaces earlier ones)
 * the occurrence the checking pass kept. Every Plan.steps occurrence is a step. */
static bool feeding(const decoding_t *d)
{
    return d->commit != NULL && d->items_seen == d->checked->items_at;
}

/* Plan.mode and StateSequence.mode: any 32-bit value, the same on every board (nanopb would
 * store the enum in an int, 16 bits on AVR, and refuse larger values as malformed). */
static bool on_mode(pb_istream_t *s, const pb_field_t *field, void **arg)
{
    decoding_t *d = (decoding_t *)*arg;
    uint32_t v;
    (void)field;
    if (length_delimited(d, s)) return false;
    if (!pb_decode_varint32(s, &v)) return false;
    d->cmd->mode = v;
    return s->bytes_left == 0; /* a fixed32 / fixed64 value is not a varint */
}

/* ---- Plan ---------------------------------------------------------------------------------- */

typedef struct {
    const decoding_t *d;
    char text[GAIT_NAME_MAX + 1];
} gait_name_t;

static bool on_gait(pb_istream_t *s, const pb_field_t *field, void **arg)
{
    gait_name_t *name = (gait_name_t *)*arg;
    size_t n = s->bytes_left;
    (void)field;
    if (!length_delimited(name->d, s)) return false;
    if (n > GAIT_NAME_MAX) {
        /* No library name is this long: an unknown gait, not a malformed message. */
        name->text[0] = '\x01';
        name->text[1] = 0;
        return pb_read(s, NULL, n);
    }
    if (!pb_read(s, (pb_byte_t *)name->text, n)) return false;
    name->text[n] = 0;
    return true;
}

static bool on_step(pb_istream_t *s, const pb_field_t *field, void **arg)
{
    decoding_t *d = (decoding_t *)*arg;
    terresoro_Step step = terresoro_Step_init_zero;
    gait_name_t name;
    uint16_t index = d->cmd->count;
    int g;
    (void)field;
    if (!length_delimited(d, s)) return false;
    name.d = d;
    name.text[0] = 0;
    step.gait.funcs.decode = on_gait;
    step.gait.arg = &name;
    if (!pb_decode_ex(s, terresoro_Step_fields, &step, PB_DECODE_NOINIT)) return false;
    d->cmd->count++;
    if (index >= TSR_MAX_STEPS) { note(d, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_MAX_STEPS); return true; }
    g = gait_find(name.text);
    if (g < 0) { note(d, terresoro_Error_ERROR_UNKNOWN_GAIT, index); return true; }
    if (step.cycles == 0 || step.cycles > 0xFFFF) {
        note(d, terresoro_Error_ERROR_INVALID_CYCLES, index);
        return true;
    }
    if (feeding(d) && !exec_push_step(d->commit, (uint8_t)g, (uint16_t)step.cycles)) {
        d->queue_refused = true;
        return false;
    }
    return true;
}

/* ---- StateSequence ----------------------------------------------------------------------- */

static bool on_states(pb_istream_t *s, const pb_field_t *field, void **arg)
{
    decoding_t *d = (decoding_t *)*arg;
    (void)field;
    if (!length_delimited(d, s)) return false;
    /* `states` is a singular bytes field: a later occurrence replaces an earlier one. */
    d->items_seen++;
    d->cmd->count = 0;
    fw_error_clear(d->content);
    while (s->bytes_left) {
        pb_byte_t state;
        uint16_t index = d->cmd->count++;
        if (!pb_read(s, &state, 1)) return false;
        if (index >= TSR_CHUNK_STATES) note(d, terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_CHUNK_STATES);
        else if (state > 15) note(d, terresoro_Error_ERROR_INVALID_STATE, index);
        else if (feeding(d) && !exec_push_state(d->commit, state)) {
            d->queue_refused = true;
            return false;
        }
    }
    d->cmd->items_at = d->items_seen;
    return true;
}

/* ---- Envelope ------------------------------------------------------------------------------ */

/* Called by pb_decode before each oneof member is decoded (option submsg_callback). The member
 * on the wire last is the body, so each one starts afresh. A Plan or StateSequence member is
 * not decoded here but consumed and kept (decode_run decodes it once the Envelope's own decoding
 * has returned): its steps then sit one pb_decode level and one Envelope struct less deep in
 * the stack, about 270 B of an Uno's RAM. Every other member is decoded by pb_decode. */
static bool on_body(pb_istream_t *s, const pb_field_t *field, void **arg)
{
    decoding_t *d = (decoding_t *)*arg;
    command_t *cmd = d->cmd;
    cmd->body = (uint8_t)field->tag;
    d->run = NULL;
    d->run_len = 0;
    if (field->tag == terresoro_Envelope_plan_tag || field->tag == terresoro_Envelope_states_tag) {
        d->run = (const uint8_t *)s->state;
        d->run_len = s->bytes_left;
        return pb_read(s, NULL, s->bytes_left);
    }
    return true;
}

/* Stage 1: the Envelope. Its struct (the size of its largest member) lives only here. */
static FW_NOINLINE bool decode_envelope(decoding_t *d, const uint8_t *msg, size_t len)
{
    terresoro_Envelope env = terresoro_Envelope_init_zero;
    pb_istream_t s = pb_istream_from_buffer(msg, len);
    d->msg = msg;
    d->msg_end = msg + len;
    env.cb_body.funcs.decode = on_body;
    env.cb_body.arg = d;
    if (!pb_decode_ex(&s, terresoro_Envelope_fields, &env, PB_DECODE_NOINIT)) return false;
    d->cmd->seq = env.seq;
    if (env.which_body == terresoro_Envelope_configure_tag) d->cmd->watchdog_ms = env.body.configure.watchdog_ms;
    return true;
}

/* Stage 2: the Plan or StateSequence member kept by on_body. */
static bool decode_run(decoding_t *d)
{
    pb_istream_t s = pb_istream_from_buffer(d->run, d->run_len);
    if (d->cmd->body == terresoro_Envelope_plan_tag) {
        terresoro_Plan plan = terresoro_Plan_init_zero;
        plan.mode.funcs.decode = on_mode;
        plan.mode.arg = d;
        plan.steps.funcs.decode = on_step;
        plan.steps.arg = d;
        if (!pb_decode_ex(&s, terresoro_Plan_fields, &plan, PB_DECODE_NOINIT)) return false;
        d->cmd->plan_id = plan.plan_id;
    } else {
        terresoro_StateSequence seq = terresoro_StateSequence_init_zero;
        seq.mode.funcs.decode = on_mode;
        seq.mode.arg = d;
        seq.states.funcs.decode = on_states;
        seq.states.arg = d;
        if (!pb_decode_ex(&s, terresoro_StateSequence_fields, &seq, PB_DECODE_NOINIT)) return false;
        d->cmd->plan_id = seq.plan_id;
    }
    return true;
}

static bool decode(decoding_t *d, const uint8_t *msg, size_t len)
{
    if (!decode_envelope(d, msg, len)) return false;
    return d->run == NULL || decode_run(d);
}

bool command_decode(const uint8_t *msg, size_t len, command_t *cmd, fw_error_t *err)
{
    decoding_t d;
    fw_error_t content = {0, 0};
    memset(cmd, 0, sizeof *cmd);
    memset(&d, 0, sizeof d);
    d.cmd = cmd;
    d.content = &content;
    if (!decode(&d, msg, len)) {
        cmd->seq = 0; /* nothing in a malformed message can be trusted, the seq included */
        FW_RETURN_ERROR(err, terresoro_Error_ERROR_UNDECODABLE, 0);
    }
    if (content.code) FW_RETURN_ERROR(err, content.code, content.detail);
    return true;
}

bool command_commit(const uint8_t *msg, size_t len, const command_t *cmd, exec_t *e, fw_error_t *err)
{
    decoding_t d;
    command_t again;
    fw_error_t content = {0, 0};
    memset(&again, 0, sizeof again);
    memset(&d, 0, sizeof d);
    d.cmd = &again;
    d.content = &content;
    d.commit = e;
    d.checked = cmd;
    if (!decode(&d, msg, len)) {
        FW_RETURN_ERROR(err, d.queue_refused ? terresoro_Error_ERROR_QUEUE_FULL
                                             : terresoro_Error_ERROR_UNDECODABLE, 0);
    }
    if (content.code || again.count != cmd->count)
        FW_RETURN_ERROR(err, terresoro_Error_ERROR_UNDECODABLE, 0);
    return true;
}
