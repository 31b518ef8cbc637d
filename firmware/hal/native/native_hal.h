/* The native board: a clock (monotonic time scaled by --speed, or in lockstep a virtual
 * millisecond counter that only the host moves: docs/simulator.md, "The clock"), output
 * buffered onto a file descriptor, limb outputs written to an optional trace file. */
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
    int lockstep_fd;   /* -1: real-time clock; else the host's clock control socket */
} native_opts_t;

typedef struct {
    fw_hal_t hal;
    double speed;
    long long start_ns;
    int lockstep;            /* the clock is virt_ms, moved by native_hal_set_time only */
    uint32_t virt_ms;
    unsigned long long tx_bytes;  /* serial bytes written since start (lockstep's AT reply) */
    int out_fd;
    FILE *trace;
    uint8_t out[4096];
    size_t out_len;
} native_hal_t;

void native_hal_init(native_hal_t *nh, double speed, int out_fd);
/* Lockstep: the clock stands at 0 until native_hal_set_time moves it. */
void native_hal_use_virtual_clock(native_hal_t *nh);
void native_hal_set_time(native_hal_t *nh, uint32_t t_ms);
int native_hal_open_trace(native_hal_t *nh, const char *path);
int native_hal_flush(native_hal_t *nh);  /* -1 when the output is gone */
void native_hal_close(native_hal_t *nh);

#ifdef __cplusplus
}
#endif
#endif
