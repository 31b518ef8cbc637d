/* Decoding: one frame's message (a terresoro.Envelope) into a command, with nanopb's pb_decode.
 * In the manner of grbl's gcode.c, this layer only reads and validates: what the command does is
 * firmware.c's business (dispatch), what is answered is report.c's.
 *
 * A Plan or StateSequence is decoded twice from the receive buffer, where its frame lies: the
 * first pass (command_decode) validates and counts and changes nothing; the second
 * (command_commit), run only once the command is accepted, feeds each step or state straight
 * into the executor's queue. No staging copy of a plan is ever held (96 B of an Uno's RAM for a
 * 32-step plan). */
#ifndef FW_COMMAND_H
#define FW_COMMAND_H
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include "executor.h"
#include "fw_error.h"
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint32_t seq;
    uint8_t body;          /* Envelope tag of the oneof member (the last one on the wire), 0: none */
    uint32_t plan_id;      /* Plan, StateSequence */
    uint32_t mode;         /* Plan, StateSequence: any uint32 (a proto3 enum is open); > 3 is refused later */
    uint32_t watchdog_ms;  /* Configure */
    uint16_t count;        /* steps (Plan) or states (StateSequence) */
    uint8_t items_at;      /* StateSequence: which occurrence of `states` holds them (0 for a Plan) */
} command_t;

/* Decode and validate. False with err set:
 *   ERROR_UNDECODABLE   the bytes are not a well-formed Envelope (this wins over anything else);
 *   ERROR_UNKNOWN_GAIT, ERROR_INVALID_CYCLES, ERROR_PLAN_TOO_LONG, ERROR_INVALID_STATE
 *                       the first content problem of a Plan or StateSequence, in wire order.
 * cmd is filled in either way (its seq is only meaningful when the Envelope decoded). */
bool command_decode(const uint8_t *msg, size_t len, command_t *cmd, fw_error_t *err);

/* Decode the same bytes again and push cmd's steps or states into e (between exec_begin and
 * exec_end). False (err: what failed) only if the queue refused an item exec_check had
 * accepted or the bytes changed since command_decode. */
bool command_commit(const uint8_t *msg, size_t len, const command_t *cmd, exec_t *e, fw_error_t *err);

#ifdef __cplusplus
}
#endif
#endif
