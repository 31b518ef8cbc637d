#include "executor.h"
#include "gaits.h"

enum { PEND_NONE = 0, PEND_CYCLE = 1, PEND_STEP = 2, PEND_STATE = 3 };

/* The events of one deadline (at most CYCLE_DONE, STEP_DONE and STATE_ENTERED or PLAN_DONE),
 * held by exec_poll until the state that follows has switched the pins: written first, their
 * frames would delay the next state's outputs at every cycle boundary by their writing time.
 * They go out in the order they happened. */
#define HELD_MAX 3
struct exec_held {
    exec_event_t ev[HELD_MAX];
    uint8_t n;
};

static void send_held(exec_t *e, struct exec_held *h)
{
    uint8_t i;
    for (i = 0; i < h->n; i++)
        if (e->on_event) e->on_event(e->event_ctx, &h->ev[i]);
    h->n = 0;
}

static void emit(exec_t *e, uint8_t kind, uint32_t t, uint8_t reason)
{
    exec_event_t ev;
    if (e->held) {
        if (e->held->n == HELD_MAX) send_held(e, e->held); /* never more than 3: but never lost */
        e->held->ev[e->held->n].kind = kind;
        e->held->ev[e->held->n].time_ms = t;
        e->held->ev[e->held->n].plan_id = e->plan_id;
        e->held->ev[e->held->n].step_index = e->step_index;
        e->held->ev[e->held->n].cycle_index = e->cycle_index;
        e->held->ev[e->held->n].state = e->state;
        e->held->ev[e->held->n].reason = reason;
        e->held->n++;
        return;
    }
    ev.kind = kind;
    ev.time_ms = t;
    ev.plan_id = e->plan_id;
    ev.step_index = e->step_index;
    ev.cycle_index = e->cycle_index;
    ev.state = e->state;
    ev.reason = reason;
    if (e->on_event) e->on_event(e->event_ctx, &ev);
}

static void clear_queues(exec_t *e)
{
    e->step_head = 0;
    e->step_count = 0;
    e->st_head = 0;
    e->st_count = 0;
    e->pending = PEND_NONE;
}

bool exec_push_step(exec_t *e, uint8_t gait, uint16_t cycles)
{
    exec_step_t *s;
    if (e->step_count >= TSR_MAX_STEPS) return false;
    s = &e->steps[(e->step_head + e->step_count) % TSR_MAX_STEPS];
    s->gait = gait;
    s->cycles = cycles;
    e->step_count++;
    return true;
}

bool exec_push_state(exec_t *e, uint8_t state)
{
    uint16_t i;
    uint8_t *b;
    if (e->st_count >= TSR_MAX_STATES) return false;
    i = (uint16_t)((e->st_head + e->st_count) % TSR_MAX_STATES);
    b = &e->states[i >> 1];
    *b = (i & 1) ? (uint8_t)((*b & 0x0F) | (state << 4)) : (uint8_t)((*b & 0xF0) | (state & 0x0F));
    e->st_count++;
    return true;
}

static uint8_t pop_state(exec_t *e)
{
    uint16_t i = e->st_head;
    uint8_t b = e->states[i >> 1];
    e->st_head = (uint16_t)((e->st_head + 1) % TSR_MAX_STATES);
    e->st_count--;
    return (i & 1) ? (uint8_t)(b >> 4) : (uint8_t)(b & 0x0F);
}

static void release_all(exec_t *e, uint32_t t)
{
    limbs_apply(&e->limbs, 0, t);
}

void exec_init(exec_t *e, const fw_hal_t *hal, exec_event_fn on_event, void *ctx, uint32_t now)
{
    limbs_init(&e->limbs, hal, TSR_UNSPOOL_MS, now);
    e->transition_ms = TSR_TRANSITION_MS;
    e->on_event = on_event;
    e->event_ctx = ctx;
    e->run = RUN_KIND_IDLE;
    e->plan_id = 0;
    e->step_index = 0;
    e->cycle_index = 0;
    e->state_pos = 0;
    e->state = 0;
    e->t_state = now;
    e->next_run = RUN_KIND_IDLE;
    e->next_plan_id = 0;
    e->start_now = 0;
    e->held = NULL;
    clear_queues(e);
}

static void enter(exec_t *e, uint8_t state, uint32_t t)
{
    const fw_hal_t *hal = e->limbs.hal;
    limbs_poll(&e->limbs, t); /* pulses that ended before t come first, so outputs stay in time order */
    e->state = state;
    e->t_state = t;
    if (hal->state) hal->state(hal->ctx, state, t);
    limbs_apply(&e->limbs, state, t);
    emit(e, EV_STATE_ENTERED, t, STOPR_NONE);
}

/* Everything queued has run: release, go idle. */
static void finish(exec_t *e, uint32_t t)
{
    e->run = RUN_KIND_IDLE;
    e->state = 0;
    release_all(e, t);
    emit(e, EV_PLAN_DONE, t, STOPR_NONE);
    clear_queues(e);
}

/* Enter the next state of whatever runs now, or finish. */
static void enter_next(exec_t *e, uint32_t t)
{
    if (e->run == RUN_KIND_GAITS) {
        if (e->step_count == 0) { finish(e, t); return; }
        enter(e, gait_state(e->steps[e->step_head].gait, e->state_pos), t);
    } else if (e->run == RUN_KIND_STATES) {
        if (e->st_count == 0) { finish(e, t); return; }
        enter(e, pop_state(e), t);
    }
}

static void switch_to_next(exec_t *e)
{
    e->run = e->next_run;
    e->plan_id = e->next_plan_id;
    e->step_index = 0;
    e->cycle_index = 0;
    e->state_pos = 0;
    e->pending = PEND_NONE;
}

/* The current state's time is up at t: move on. */
static void advance(exec_t *e, uint32_t t)
{
    if (e->run == RUN_KIND_GAITS) {
        const exec_step_t *step = &e->steps[e->step_head];
        uint8_t end_step = 0;
        e->state_pos++;
        if (e->state_pos >= gait_len(step->gait)) {
            emit(e, EV_CYCLE_DONE, t, STOPR_NONE);
            e->state_pos = 0;
            if (e->cycle_index + 1 >= step->cycles || e->pending == PEND_CYCLE) end_step = 1;
            else e->cycle_index++;
        }
        if (end_step) {
            emit(e, EV_STEP_DONE, t, STOPR_NONE);
            e->step_head = (uint8_t)((e->step_head + 1) % TSR_MAX_STEPS);
            e->step_count--;
            e->step_index++;
            e->cycle_index = 0;
            if (e->pending == PEND_CYCLE || e->pending == PEND_STEP) switch_to_next(e);
        }
    } else if (e->run == RUN_KIND_STATES) {
        e->cycle_index++;
        if (e->pending) switch_to_next(e);
    }
    enter_next(e, t);
}

void exec_poll(exec_t *e, uint32_t now)
{
    while (e->run != RUN_KIND_IDLE) {
        uint32_t deadline = e->t_state + e->transition_ms;
        struct exec_held held;
        if ((int32_t)(now - deadline) < 0) break;
        held.n = 0;
        e->held = &held;
        advance(e, deadline);
        e->held = NULL;
        send_held(e, &held);
    }
    limbs_poll(&e->limbs, now);
}

bool exec_next_deadline(const exec_t *e, uint32_t *t)
{
    uint32_t pulse;
    bool any = e->run != RUN_KIND_IDLE;
    if (any) *t = e->t_state + e->transition_ms;
    if (limbs_next_deadline(&e->limbs, &pulse) && (!any || (int32_t)(pulse - *t) < 0)) {
        *t = pulse;
        any = true;
    }
    return any;
}

uint8_t exec_latest_kind(const exec_t *e)
{
    return e->pending ? e->next_run : e->run;
}

bool exec_check(const exec_t *e, uint8_t is_states, uint32_t plan_id, uint32_t mode, uint16_t n,
                fw_error_t *err)
{
    uint16_t cap = is_states ? TSR_MAX_STATES : TSR_MAX_STEPS;
    uint16_t used;
    if (mode > MODE_APPEND) FW_RETURN_ERROR(err, EXEC_BAD_MODE, 0);
    if (mode == MODE_APPEND) {
        uint8_t want = is_states ? RUN_KIND_STATES : RUN_KIND_GAITS;
        uint32_t latest = e->pending ? e->next_plan_id : e->plan_id;
        if (exec_latest_kind(e) != want || latest != plan_id) FW_RETURN_ERROR(err, EXEC_BAD_MODE, 0);
        used = is_states ? e->st_count : e->step_count;
        if (n > cap - used) FW_RETURN_ERROR(err, EXEC_QUEUE_FULL, (uint32_t)(cap - used));
        return true;
    }
    /* A replacement after the current step keeps that step in the queue. */
    if (!is_states && mode != MODE_REPLACE_NOW && e->run == RUN_KIND_GAITS) cap--;
    if (n > cap) FW_RETURN_ERROR(err, EXEC_PLAN_TOO_LONG, cap);
    return true;
}

void exec_begin(exec_t *e, uint8_t is_states, uint32_t plan_id, uint8_t mode, uint32_t now)
{
    e->start_now = 0;
    if (mode == MODE_APPEND) return;
    if (mode == MODE_REPLACE_NOW || e->run == RUN_KIND_IDLE) {
        if (e->run != RUN_KIND_IDLE) emit(e, EV_STOPPED, now, STOPR_REPLACED);
        clear_queues(e);
        e->start_now = 1;
    } else {
        /* REPLACE_AFTER_CYCLE / _STEP: keep only what runs now, queue the new run behind it. */
        if (e->run == RUN_KIND_GAITS) {
            if (e->step_count > 1) e->step_count = 1;
            e->pending = (mode == MODE_REPLACE_AFTER_CYCLE) ? PEND_CYCLE : PEND_STEP;
        } else {
            e->pending = PEND_STATE; /* a state sequence switches after its current state */
            e->step_head = 0;
            e->step_count = 0;
        }
        e->st_head = 0;
        e->st_count = 0;
    }
    e->next_run = is_states ? RUN_KIND_STATES : RUN_KIND_GAITS;
    e->next_plan_id = plan_id;
}

void exec_end(exec_t *e, uint32_t now)
{
    if (!e->start_now) return;
    e->start_now = 0;
    switch_to_next(e);
    /* The new run starts now; limbs go straight from the old state to the new one. */
    enter_next(e, now);
}

void exec_stop(exec_t *e, uint8_t reason, uint32_t now)
{
    uint8_t was_running = e->run != RUN_KIND_IDLE;
    release_all(e, now);
    if (was_running) emit(e, EV_STOPPED, now, reason);
    e->run = RUN_KIND_IDLE;
    e->state = 0;
    clear_queues(e);
}

uint16_t exec_queued(const exec_t *e)
{
    if (e->run == RUN_KIND_GAITS) return e->step_count;
    if (e->run == RUN_KIND_STATES) return (uint16_t)(e->st_count + 1);
    return 0;
}
