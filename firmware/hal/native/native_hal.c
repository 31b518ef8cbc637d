#include "native_hal.h"
#include <errno.h>
#include <poll.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static long long mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static uint32_t nh_millis(void *ctx)
{
    native_hal_t *nh = (native_hal_t *)ctx;
    double ms;
    if (nh->lockstep) return nh->virt_ms;
    ms = (double)(mono_ns() - nh->start_ns) * nh->speed / 1e6;
    return (uint32_t)(unsigned long long)ms;
}

static void nh_write(void *ctx, const uint8_t *data, size_t len)
{
    native_hal_t *nh = (native_hal_t *)ctx;
    while (len) {
        size_t room = sizeof nh->out - nh->out_len, n = len < room ? len : room;
        memcpy(nh->out + nh->out_len, data, n);
        nh->out_len += n;
        data += n;
        len -= n;
        if (nh->out_len == sizeof nh->out) native_hal_flush(nh);
    }
}

static void nh_limb(void *ctx, uint8_t limb, uint8_t drive, uint32_t t_ms)
{
    native_hal_t *nh = (native_hal_t *)ctx;
    static const char code[3] = {'C', 'F', 'R'};
    if (nh->trace) {
        fprintf(nh->trace, "%lu L %u %c\n", (unsigned long)t_ms, (unsigned)limb, code[drive % 3]);
        fflush(nh->trace);
    }
}

static void nh_state(void *ctx, uint8_t state, uint32_t t_ms)
{
    native_hal_t *nh = (native_hal_t *)ctx;
    if (nh->trace) {
        fprintf(nh->trace, "%lu S %u\n", (unsigned long)t_ms, (unsigned)state);
        fflush(nh->trace);
    }
}

void native_hal_init(native_hal_t *nh, double speed, int out_fd)
{
    memset(nh, 0, sizeof *nh);
    nh->speed = speed;
    nh->start_ns = mono_ns();
    nh->out_fd = out_fd;
    nh->hal.millis = nh_millis;
    nh->hal.write = nh_write;
    nh->hal.limb = nh_limb;
    nh->hal.state = nh_state;
    nh->hal.stack_free = NULL;
    nh->hal.ctx = nh;
}

void native_hal_use_virtual_clock(native_hal_t *nh)
{
    nh->lockstep = 1;
    nh->virt_ms = 0;
}

void native_hal_set_time(native_hal_t *nh, uint32_t t_ms)
{
    nh->virt_ms = t_ms;
}

int native_hal_open_trace(native_hal_t *nh, const char *path)
{
    nh->trace = fopen(path, "w");
    if (!nh->trace) {
        fprintf(stderr, "program: cannot open trace file '%s': %s\n", path, strerror(errno));
        return -1;
    }
    setvbuf(nh->trace, NULL, _IOLBF, 0);
    fprintf(nh->trace, "# terresoro limb trace v1\n");
    fflush(nh->trace);
    return 0;
}

int native_hal_flush(native_hal_t *nh)
{
    size_t off = 0;
    while (off < nh->out_len) {
        ssize_t n = write(nh->out_fd, nh->out + off, nh->out_len - off);
        if (n > 0) { off += (size_t)n; nh->tx_bytes += (unsigned long long)n; continue; }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && nh->lockstep) {
            /* In lockstep the host reads everything before it moves the clock on, so a full
             * pty buffer only means its reader is behind: wait for it rather than drop bytes
             * (a dropped event would make the run depend on the machine's load). */
            struct pollfd p = {nh->out_fd, POLLOUT, 0};
            if (poll(&p, 1, 1000) > 0) continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EIO)) {
            /* pty with no reader or a full line buffer: a board's UART would drop it too */
            break;
        }
        nh->out_len = 0;
        return -1;
    }
    nh->out_len = 0;
    return 0;
}

void native_hal_close(native_hal_t *nh)
{
    native_hal_flush(nh);
    if (nh->trace) fclose(nh->trace);
    nh->trace = NULL;
}
