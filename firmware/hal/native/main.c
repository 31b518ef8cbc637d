/* The native build: the firmware core as a real program a host talks to.
 *
 *   program [--pty | --stdio] [--speed S] [--trace FILE] [--watchdog-ms N]
 *
 * --stdio (default): frames on stdin/stdout (exits when stdin closes).
 * --pty: opens a pseudo-terminal, prints "PTY /dev/pts/N", serves frames on it until
 *        SIGINT/SIGTERM; a host may close and reopen the slave at any time.
 * --speed S: the firmware clock runs S times faster than wall time.
 * --trace FILE: line-buffered limb trace (docs/protocol.md, "Trace format").
 */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "firmware.h"
#include "native_hal.h"
#include "pty_port.h"

#ifndef PIO_UNIT_TESTING

static volatile sig_atomic_t g_quit = 0;
static void on_signal(int sig) { (void)sig; g_quit = 1; }

static void usage(FILE *f)
{
    fprintf(f, "usage: program [--pty | --stdio] [--speed S] [--trace FILE] [--watchdog-ms N]\n");
}

static int parse_args(int argc, char **argv, native_opts_t *o)
{
    int i;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--pty")) o->use_pty = 1;
        else if (!strcmp(a, "--stdio")) o->use_pty = 0;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) { usage(stdout); exit(0); }
        else if ((!strcmp(a, "--speed") || !strcmp(a, "--trace") || !strcmp(a, "--watchdog-ms"))
                 && i + 1 >= argc) {
            fprintf(stderr, "program: %s needs a value\n", a);
            return -1;
        } else if (!strcmp(a, "--speed")) {
            char *end;
            double s = strtod(argv[++i], &end);
            if (*end || !(s >= 1.0) || s > 1e6) {
                fprintf(stderr, "program: --speed must be a number >= 1, got '%s'\n", argv[i]);
                return -1;
            }
            o->speed = s;
        } else if (!strcmp(a, "--trace")) {
            o->trace_path = argv[++i];
        } else if (!strcmp(a, "--watchdog-ms")) {
            char *end;
            long v = strtol(argv[++i], &end, 10);
            if (*end || v < 0) {
                fprintf(stderr, "program: --watchdog-ms must be an integer >= 0, got '%s'\n", argv[i]);
                return -1;
            }
            o->watchdog_ms = (long)v;
        } else {
            fprintf(stderr, "program: unknown argument '%s'\n", a);
            usage(stderr);
            return -1;
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    native_opts_t opts;
    native_hal_t nh;
    static fw_t fw;
    int in_fd, slave_keep = -1;
    struct sigaction sa;

    memset(&opts, 0, sizeof opts);
    opts.speed = 1.0;
    opts.watchdog_ms = -1;
    if (parse_args(argc, argv, &opts) < 0) return 2;

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    if (opts.use_pty) {
        in_fd = pty_port_open("program", &slave_keep, STDOUT_FILENO);
        if (in_fd < 0) return 1;
        native_hal_init(&nh, opts.speed, in_fd);
    } else {
        in_fd = STDIN_FILENO;
        native_hal_init(&nh, opts.speed, STDOUT_FILENO);
    }
    if (opts.trace_path && native_hal_open_trace(&nh, opts.trace_path) < 0) return 1;

    fw_init(&fw, &nh.hal, (uint32_t)opts.speed);
    if (opts.watchdog_ms >= 0) fw_set_watchdog(&fw, (uint32_t)opts.watchdog_ms);
    native_hal_flush(&nh);

    while (!g_quit) {
        struct pollfd p;
        uint8_t buf[512];
        p.fd = in_fd;
        p.events = POLLIN;
        p.revents = 0;
        /* 1 ms wall: the executor's deadlines are absolute, so this only limits how late an
         * output can be, never how the schedule drifts. */
        if (poll(&p, 1, 1) > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR))) {
            ssize_t n = read(in_fd, buf, sizeof buf);
            if (n > 0) {
                fw_rx(&fw, buf, (size_t)n);
            } else if (!opts.use_pty && (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN))) {
                break; /* stdin closed */
            } else if (opts.use_pty && n <= 0) {
                usleep(1000); /* no host on the slave right now */
            }
        }
        fw_poll(&fw);
        if (native_hal_flush(&nh) < 0 && !opts.use_pty) break; /* stdout closed */
    }
    native_hal_close(&nh);
    if (slave_keep >= 0) close(slave_keep);
    return 0;
}

#endif /* PIO_UNIT_TESTING */
