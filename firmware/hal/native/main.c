/* The native build: the firmware core as a real program a host talks to.
 *
 *   program [--pty | --stdio] [--speed S] [--trace FILE] [--watchdog-ms N] [--lockstep-fd N]
 *
 * --stdio (default): frames on stdin/stdout (exits when stdin closes).
 * --pty: opens a pseudo-terminal, prints "PTY /dev/pts/N", serves frames on it until
 *        SIGINT/SIGTERM or until the process that started it is gone; a host may close and
 *        reopen the slave at any time.
 * --speed S: the firmware clock runs S times faster than wall time.
 * --trace FILE: line-buffered limb trace (docs/protocol.md, "Trace format").
 * --lockstep-fd N: the clock is the host's: it stands still until a line "ADVANCE T" on fd N
 *        moves it to T ms (one millisecond at a time, so every deadline is met on time), then
 *        "AT T TX NEXT" answers (TX: serial bytes written so far; NEXT: the firmware's next
 *        deadline in ms, "-" if none: until then it writes nothing unless sent something, so
 *        the host may let time pass without moving it). "NOW" answers without moving.
 *        Serial input is handled at the standing time. EOF on fd N ends the program.
 *        docs/simulator.md, "The clock".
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

/* The process that started the program. A pty serves until a signal, and a host killed
 * outright (SIGKILL: a test's timeout) sent none: its firmware walked on for hours. So the
 * free-running loop ends when the program is reparented. (Not PR_SET_PDEATHSIG: that fires
 * when the starting *thread* ends, and a host may start the firmware from a worker thread.) */
static pid_t g_parent;
#define PARENT_CHECK_EVERY 100 /* free-running loop passes (about 1 ms each) */

static void usage(FILE *f)
{
    fprintf(f, "usage: program [--pty | --stdio] [--speed S] [--trace FILE] [--watchdog-ms N]"
               " [--lockstep-fd N]\n");
}

static int parse_args(int argc, char **argv, native_opts_t *o)
{
    int i;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--pty")) o->use_pty = 1;
        else if (!strcmp(a, "--stdio")) o->use_pty = 0;
        else if (!strcmp(a, "--help") || !strcmp(a, "-h")) { usage(stdout); exit(0); }
        else if ((!strcmp(a, "--speed") || !strcmp(a, "--trace") || !strcmp(a, "--watchdog-ms")
                  || !strcmp(a, "--lockstep-fd")) && i + 1 >= argc) {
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
        } else if (!strcmp(a, "--lockstep-fd")) {
            char *end;
            long v = strtol(argv[++i], &end, 10);
            if (*end || v < 0 || fcntl((int)v, F_GETFD) < 0) {
                fprintf(stderr, "program: --lockstep-fd must be an open file descriptor, got '%s'\n", argv[i]);
                return -1;
            }
            o->lockstep_fd = (int)v;
        } else {
            fprintf(stderr, "program: unknown argument '%s'\n", a);
            usage(stderr);
            return -1;
        }
    }
    return 0;
}

/* Everything the host has sent so far, handled at the current time. 0, or -1 when the input
 * is gone (stdio: stdin closed). */
static int take_input(fw_t *fw, int in_fd, int use_pty, int wait_ms)
{
    struct pollfd p;
    uint8_t buf[512];
    p.fd = in_fd;
    p.events = POLLIN;
    p.revents = 0;
    while (poll(&p, 1, wait_ms) > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR))) {
        ssize_t n = read(in_fd, buf, sizeof buf);
        if (n > 0) {
            fw_rx(fw, buf, (size_t)n);
        } else if (!use_pty && (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN))) {
            return -1; /* stdin closed */
        } else {
            break; /* pty: no host on the slave right now */
        }
        wait_ms = 0;
        p.revents = 0;
    }
    return 0;
}

typedef struct {
    char line[64];
    size_t len;
} control_t;

/* One control line: "ADVANCE T" or "NOW". Answers "AT T TX NEXT". 0, or -1 on a malformed line. */
static int control_line(const char *line, fw_t *fw, native_hal_t *nh, int ctl_fd, int in_fd,
                        int use_pty)
{
    unsigned long target;
    uint32_t next;
    char *end;
    if (!strncmp(line, "ADVANCE ", 8)) {
        target = strtoul(line + 8, &end, 10);
        if (*end || end == line + 8) return -1;
        /* The host sends nothing while it waits for AT, so what it sent is all here now. */
        if (take_input(fw, in_fd, use_pty, 0) < 0) return -1;
        while (nh->virt_ms < target) {
            native_hal_set_time(nh, nh->virt_ms + 1);
            fw_poll(fw);
            native_hal_flush(nh);
        }
    } else if (strcmp(line, "NOW") != 0) {
        return -1;
    }
    if (take_input(fw, in_fd, use_pty, 0) < 0) return -1;
    fw_poll(fw);
    native_hal_flush(nh);
    if (fw_next_deadline(fw, &next))
        dprintf(ctl_fd, "AT %lu %llu %lu\n", (unsigned long)nh->virt_ms, nh->tx_bytes,
                (unsigned long)next);
    else
        dprintf(ctl_fd, "AT %lu %llu -\n", (unsigned long)nh->virt_ms, nh->tx_bytes);
    return 0;
}

/* Reads what the host's clock control sent and carries out every complete line.
 * 0, or -1 when the control channel closed or said something malformed. */
static int take_control(control_t *c, fw_t *fw, native_hal_t *nh, int ctl_fd, int in_fd,
                        int use_pty)
{
    char buf[128];
    ssize_t n = read(ctl_fd, buf, sizeof buf);
    ssize_t i;
    if (n <= 0) return (n < 0 && errno == EINTR) ? 0 : -1;
    for (i = 0; i < n; i++) {
        if (buf[i] != '\n') {
            if (c->len + 1 >= sizeof c->line) return -1;
            c->line[c->len++] = buf[i];
            continue;
        }
        c->line[c->len] = '\0';
        c->len = 0;
        if (control_line(c->line, fw, nh, ctl_fd, in_fd, use_pty) < 0) {
            fprintf(stderr, "program: bad lockstep control line '%s'\n", c->line);
            return -1;
        }
    }
    return 0;
}

/* The lockstep main loop: no time passes but what the host's ADVANCE lines move. */
static void run_lockstep(fw_t *fw, native_hal_t *nh, int in_fd, int use_pty, int ctl_fd)
{
    control_t c;
    c.len = 0;
    while (!g_quit) {
        struct pollfd p[2];
        p[0].fd = in_fd;
        p[0].events = POLLIN;
        p[1].fd = ctl_fd;
        p[1].events = POLLIN;
        p[0].revents = p[1].revents = 0;
        if (poll(p, 2, 100) <= 0) continue;
        if (p[0].revents & (POLLIN | POLLHUP | POLLERR)) {
            if (take_input(fw, in_fd, use_pty, 0) < 0) break;
            fw_poll(fw);
            native_hal_flush(nh);
            if (use_pty && (p[0].revents & POLLHUP)) usleep(1000); /* no host on the slave */
        }
        if ((p[1].revents & (POLLIN | POLLHUP | POLLERR))
            && take_control(&c, fw, nh, ctl_fd, in_fd, use_pty) < 0)
            break;
    }
}

int main(int argc, char **argv)
{
    native_opts_t opts;
    native_hal_t nh;
    static fw_t fw;
    int in_fd, slave_keep = -1;
    unsigned long passes = 0;
    struct sigaction sa;

    memset(&opts, 0, sizeof opts);
    opts.speed = 1.0;
    opts.watchdog_ms = -1;
    opts.lockstep_fd = -1;
    if (parse_args(argc, argv, &opts) < 0) return 2;
    g_parent = getppid();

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
    if (opts.lockstep_fd >= 0) native_hal_use_virtual_clock(&nh);

    /* In lockstep the clock has no rate against wall time; Info reports 1. */
    fw_init(&fw, &nh.hal, opts.lockstep_fd >= 0 ? 1u : (uint32_t)opts.speed);
    if (opts.watchdog_ms >= 0) fw_set_watchdog(&fw, (uint32_t)opts.watchdog_ms);
    native_hal_flush(&nh);

    if (opts.lockstep_fd >= 0) run_lockstep(&fw, &nh, in_fd, opts.use_pty, opts.lockstep_fd);
    while (!g_quit && opts.lockstep_fd < 0) {
        struct pollfd p;
        uint8_t buf[512];
        if (++passes % PARENT_CHECK_EVERY == 0 && getppid() != g_parent) break; /* host gone */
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
