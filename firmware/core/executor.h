/* The gait executor: a non-blocking state machine driven by millis(), in the manner of grbl's
 * planner buffer + stepper. What runs is either a queue of steps {gait, cycles} or a buffer of
 * ad-hoc curl states. State k of a run starts at exactly t0 + k * transition_ms: each deadline
 * is computed from the previous deadline, never from "now", so lateness of the loop never
 * accumulates into drift.
 *
 * Validation of the content (gait names, cycles, states) happens while decoding; this module
 * checks only what depends on what is running (capacity, APPEND target) and then commits. */
#ifndef FW_EXECUTOR_H
#define FW_EXECUTOR_H
#include <stdint.h>
#include <stdbool.h>
#include "config.h"
#include "fw_error.h"
#include "limbs.h"
#ifdef __cplusplus
extern "C" {
#endif

/* The proto's enums, copied so that the executor needs no protobuf header; report.c and
 * firmware.c tie every value to the generated terresoro.pb.h with _Static_assert. */
enum { RUN_KIND_IDLE = 0, RUN_KIND_GAITS = 1, RUN_KIND_STATES = 2 }; /* RunState */
enum { MODE_REPLACE_NOW = 0, MODE_REPLACE_AFTER_CYCLE = 1, MODE_REPLACE_AFTER_STEP = 2,
       MODE_APPEND = 3 };                                          /* Replace */
enum { EV_BOOT = 1, EV_STATE_ENTERED = 2, EV_CYCLE_DONE = 3, EV_STEP_DONE = 4,
       EV_PLAN_DONE = 5, EV_STOPPED = 6 };                          /* EventKind */
enum { STOPR_NONE = 0, STOPR_HOST = 1, STOPR_WATCHDOG = 2, STOPR_REPLACED = 3 }; /* StopReason */
/* The errors exec_check reports (Error) */
enum { EXEC_PLAN_TOO_LONG = 4, EXEC_QUEUE_FULL = 7, EXEC_BAD_MODE = 10 };

typedef struct {
    uint8_t gait;
    uint16_t cycles;
} exec_step_t;

typedef struct {
    uint8_t kind, state, reason;
    uint32_t time_ms, plan_id, step_index, cycle_index;
} exec_event_t;

typedef void (*exec_event_fn)(void *ctx, const exec_event_t *ev);

typedef struct {
    limbs_t limbs;
    uint16_t transition_ms;
    exec_event_fn on_event;
    void *event_ctx;

    uint8_t run;          /* RUN_KIND_*: what the current state belongs to */
    uint32_t plan_id;
    uint32_t step_index;  /* step within the plan */
    uint32_t cycle_index; /* cycle within the step; for a state sequence: index of the state */
    uint8_t state_pos;    /* position of the current state in its gait's cycle */
    uint8_t state;        /* curl state entered last */
    uint32_t t_state;     /* scheduled start of the current state */

    exec_step_t steps[TSR_MAX_STEPS]; /* ring; steps[step_head] is the running step */
    uint8_t step_head, step_count;
    uint8_t states[(TSR_MAX_STATES + 1) / 2]; /* ring of states not yet entered, 2 per byte */
    uint16_t st_head, st_count;

    /* A replacement waiting for a boundary (REPLACE_AFTER_CYCLE / _STEP). Its content is
     * already in the queue (after the running step) or in the state buffer. */
    uint8_t pending;      /* 0, or the boundary: 1 = cycle, 2 = step, 3 = state */
    uint8_t next_run;
    uint32_t next_plan_id;
    uint8_t start_now;    /* between exec_begin and exec_end: the new run starts at once */
    struct exec_held *held; /* while exec_poll advances: events held until the pins switched */
} exec_t;

void exec_init(exec_t *e, const fw_hal_t *hal, exec_event_fn on_event, void *ctx, uint32_t now);

/* Can `n` steps (is_states = 0) or states (is_states = 1) under plan_id / mode be accepted
 * now? False with err = EXEC_BAD_MODE, EXEC_QUEUE_FULL or EXEC_PLAN_TOO_LONG and the detail
 * docs/protocol.md gives. mode is the wire value: anything above MODE_APPEND is a bad mode. */
bool exec_check(const exec_t *e, uint8_t is_states, uint32_t plan_id, uint32_t mode, uint16_t n,
                fw_error_t *err);
/* Commit what exec_check accepted, in three calls: exec_begin (drops or truncates what runs,
 * as the mode says), one exec_push_* per step or state, exec_end (starts the new run if it
 * starts now). The firmware decodes the command a second time to feed exec_push_*, so no
 * staging copy of a plan is ever held in RAM. */
void exec_begin(exec_t *e, uint8_t is_states, uint32_t plan_id, uint8_t mode, uint32_t now);
bool exec_push_step(exec_t *e, uint8_t gait, uint16_t cycles); /* false: the queue is full */
bool exec_push_state(exec_t *e, uint8_t state);                 /* false: the buffer is full */
void exec_end(exec_t *e, uint32_t now);

/* Release all limbs at once, drop everything queued, report STOPPED(reason) if running. */
void exec_stop(exec_t *e, uint8_t reason, uint32_t now);
/* Advance through every deadline up to now. Call often. */
void exec_poll(exec_t *e, uint32_t now);
/* The earliest moment exec_poll has something to do (a state's end, an unspool pulse's end)
 * into *t; false when nothing is scheduled (idle, every pulse over). */
bool exec_next_deadline(const exec_t *e, uint32_t *t);

uint16_t exec_queued(const exec_t *e); /* steps (or states) still to run, the current one included */
/* What is accepted: the queue depth for the latest plan (pending one if any). */
uint8_t exec_latest_kind(const exec_t *e);

#ifdef __cplusplus
}
#endif
#endif
