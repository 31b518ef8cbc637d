/* The firmware's one error convention, after nanopb's PB_RETURN_ERROR: every function that can
 * fail returns bool (true = done), and its caller checks it; the reason travels in one
 * fw_error_t the caller passes down: a terresoro.Error code and its detail, the first problem
 * found kept (a later one never overwrites it). */
#ifndef FW_ERROR_H
#define FW_ERROR_H
#include <stdbool.h>
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t code;     /* terresoro_Error; ERROR_NONE (0) while nothing went wrong */
    uint32_t detail;  /* as docs/protocol.md says for that code */
} fw_error_t;

/* Record code/detail unless an earlier problem is recorded; always false, so that
 * `return fw_fail(err, ...)` reads as "fail with this reason". */
static inline bool fw_fail(fw_error_t *err, uint8_t code, uint32_t detail)
{
    if (err->code == 0) {
        err->code = code;
        err->detail = detail;
    }
    return false;
}

/* Forget what was recorded (the start of a new attempt). */
static inline void fw_error_clear(fw_error_t *err)
{
    err->code = 0;
    err->detail = 0;
}

#define FW_RETURN_ERROR(err, code, detail) return fw_fail((err), (code), (detail))

#ifdef __cplusplus
}
#endif
#endif
