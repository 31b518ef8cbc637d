/* The native board: monotonic clock scaled by --speed, output buffered onto a file
 * descriptor, limb outputs written to an optional trace file. */
#ifndef NATIVE_HAL_H
#define NATIVE_HAL_H
#include <stdint.h>
#include <stdio.h>
#include "hal.h"
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int use_pty;
    double speed;
    const char *trace_path;
    long watchdog_ms;  /* -1: the build default */
} native_opts_t;

typedef struct {
    fw_hal_t hal;
    double speed;
    long long start_ns;
    int out_fd;
    FILE *trace;
    uint8_t out[4096];
    size_t out_len;
} native_hal_t;

void native_hal_init(native_hal_t *nh, double speed, int out_fd);
int native_hal_open_trace(native_hal_t *nh, const char *path);
int native_hal_flush(native_hal_t *nh);  /* -1 when the output is gone */
void native_hal_close(native_hal_t *nh);

#ifdef __cplusplus
}
#endif
#endif
