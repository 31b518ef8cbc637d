/* The flashed firmware image under simavr: an ATmega328P (Arduino Uno) at 16 MHz whose UART0 is
 * a pseudo-terminal and whose limb pins are traced on the AVR's cycle clock.
 *
 *   avr-emulator FIRMWARE.elf [--mcu NAME] [--freq HZ] [--speed S | --speed max]
 *                [--trace FILE] [--uart-log FILE] [--lockstep-fd N [--lockstep-idle-ms MS]]
 *
 * Prints "PTY /dev/pts/N" (like the native program) and serves it until SIGINT/SIGTERM.
 * --speed S   pace the emulated clock to S times wall time (default 1 = real time); if the
 *             emulation cannot keep up it simply runs as fast as it can. "max": never wait.
 * --lockstep-fd N  the host owns the clock (LOCKSTEP.md, docs/avr-emulation.md "Lockstep"):
 *             the AVR stands still at cycle 0 and runs only on "ADVANCE T" (to T ms of the cycle
 *             clock, answered "AT T TX") or to deliver serial bytes that came while it stood
 *             (until the UART has taken them all and its transmitter was then idle 2 ms, or
 *             --lockstep-idle-ms MS).
 *             EOF on fd N ends the program. --speed does not apply.
 * --trace     limb trace in the native program's format (docs/protocol.md "Trace format") with
 *             times in ms from the cycle counter, as decimals: "<t_ms> L <limb> <F|R|C>", plus
 *             "<t_ms> S <state>" whenever the set of curled limbs changes.
 * --uart-log  every byte the firmware reads from UDR0 ("<cycle> R <hex>") and writes to it
 *             ("<cycle> T <hex>"): bench/avr_timing.py measures frame handling time from it.
 *
 * Our own small UART bridge rather than simavr's uart_pty part: single-threaded (the emulated
 * cycle clock is the only clock; no thread feeds bytes at wall-clock moments), no /tmp symlink
 * shared between concurrent emulators, and the pty is raw from the start.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "pty_port.h"   /* firmware/hal/native/: the same port as the native program */

#include <simavr/avr_extint.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>

/* The firmware's default pin map (firmware/core/config.h, TSR_LIMB<i>_A/_B: 2,3 / 5,6 / 9,10 /
 * 11,12) on the Uno's ports: D2..D7 are PD2..PD7, D8..D13 are PB0..PB5. */
typedef struct { char port; int bit; } pin_t;
static const pin_t PIN_A[4] = {{'D', 2}, {'D', 5}, {'B', 1}, {'B', 3}};
static const pin_t PIN_B[4] = {{'D', 3}, {'D', 6}, {'B', 2}, {'B', 4}};

/* Every pin change of one limb update (limbs_apply writes up to 8 pins, a few us apart) is one
 * event at the time of its first pin change: the host's simulator groups limb changes by equal
 * times, as the native program writes them. Firmware events are at least 1 ms apart. */
#define BURST_US 200

enum { COAST = 0, FORWARD = 1, REVERSE = 2, BOTH = 3 };
static const char DRIVE_CODE[4] = {'C', 'F', 'R', 'X'};  /* X: both inputs high (never by design) */

static avr_t *avr;
static volatile sig_atomic_t g_quit = 0;
static int pty_fd = -1;
static FILE *trace, *uart_log;

static uint8_t pin_a[4], pin_b[4];   /* the pins as the firmware last set them */
static uint8_t drive_out[4];          /* the drive last written to the trace */
static uint8_t state_out;             /* the curled set last written to the trace */
static int burst_open;
static avr_cycle_count_t burst_start;

static uint8_t in_queue[4096];        /* host bytes not yet given to the UART */
static size_t in_head, in_len;
static int uart_xoff;
static uint8_t out_buf[4096];         /* firmware bytes not yet written to the pty */
static size_t out_len;
static unsigned long long tx_total;   /* bytes written to the pty since start (lockstep's TX) */
static avr_cycle_count_t last_tx_cycle;   /* when the firmware last wrote UDR0 */
static avr_uart_t *uart0;             /* simavr's UART0: its input FIFO and byte time */

/* Lockstep (--lockstep-fd): the host's control channel, and how long the UART transmitter must
 * stay idle after the last serial byte was delivered before the AVR stands still again: 2 ms by
 * LOCKSTEP.md; --lockstep-idle-ms sets it (the firmware computes 6.6 ms on a 32-step Plan before
 * its Ack's first byte, so terresoro.link.avr asks for more). */
#define LOCKSTEP_IDLE_MS 2
static unsigned long lockstep_idle_ms = LOCKSTEP_IDLE_MS;
/* A firmware that never reads its UART (or never stops sending) would keep a settling run going
 * forever: give up after this much AVR time, and say so on stderr. */
#define LOCKSTEP_SETTLE_MAX_MS 1000
/* With nobody reading the pty a lockstep write waits this long (wall) before dropping bytes. */
#define LOCKSTEP_WRITE_WAIT_MS 2000
static int lockstep_fd = -1;
static int cpu_state = cpu_Running;
static size_t feed_allow = SIZE_MAX;  /* queued bytes the UART may take now (lockstep: one frame) */

static int announce_fd = 1;         /* our real stdout: only the PTY line goes there */

static void on_signal(int sig) { (void)sig; g_quit = 1; }

static double cycle_ms(avr_cycle_count_t c) { return (double)c * 1000.0 / (double)avr->frequency; }

static uint8_t drive_of(int limb) { return (uint8_t)(pin_a[limb] | (pin_b[limb] << 1)); }

/* ---- limb trace ---------------------------------------------------------------------------- */
static avr_cycle_count_t burst_end(avr_t *a, avr_cycle_count_t when, void *param)
{
    int i;
    uint8_t state = 0;
    double t = cycle_ms(burst_start);
    (void)a; (void)when; (void)param;
    burst_open = 0;
    for (i = 0; i < 4; i++)
        if (drive_of(i) == FORWARD) state |= (uint8_t)(1 << (3 - i));   /* limb0 = MSB */
    if (trace && state != state_out) fprintf(trace, "%.4f S %u\n", t, state);
    state_out = state;
    for (i = 0; i < 4; i++) {
        uint8_t d = drive_of(i);
        if (d == drive_out[i]) continue;   /* e.g. R -> C -> F: only F is a change */
        drive_out[i] = d;
        if (trace) fprintf(trace, "%.4f L %d %c\n", t, i, DRIVE_CODE[d]);
    }
    if (trace) fflush(trace);
    return 0;
}

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int limb = (int)((intptr_t)param >> 1), side = (int)((intptr_t)param & 1);
    (void)irq;
    if (side == 0) pin_a[limb] = value ? 1 : 0;
    else pin_b[limb] = value ? 1 : 0;
    if (!burst_open) {
        burst_open = 1;
        burst_start = avr->cycle;
        avr_cycle_timer_register_usec(avr, BURST_US, burst_end, NULL);
    }
}

static void hook_pin(pin_t p, int limb, int side)
{
    avr_irq_t *irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(p.port), p.bit);
    avr_irq_register_notify(irq, on_pin, (void *)(intptr_t)((limb << 1) | side));
}

/* ---- UART <-> pty -------------------------------------------------------------------------- */
static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (uart_log) fprintf(uart_log, "%llu T %02x\n", (unsigned long long)avr->cycle, value & 0xFF);
    last_tx_cycle = avr->cycle;
    if (out_len < sizeof out_buf) out_buf[out_len++] = (uint8_t)value;
    /* else: the host is not reading; a board's UART would lose the byte too */
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xoff = 0;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xoff = 1;
}

/* UDR0 reads go to simavr's UART first; we only watch what the firmware takes. */
#define UDR0_ADDR 0xC6
static avr_io_read_t udr_read_orig;
static void *udr_read_param;
static uint8_t udr_read(avr_t *a, avr_io_addr_t addr, void *param)
{
    uint8_t v = udr_read_orig(a, addr, udr_read_param);
    (void)param;
    fprintf(uart_log, "%llu R %02x\n", (unsigned long long)a->cycle, v);
    return v;
}

/* Firmware -> host. Paced runs drop what the pty will not take (nobody reading: the bytes are
 * lost as on a wire); lockstep waits for the reader (the AVR's clock stands still meanwhile, so
 * waiting costs no AVR time), so what the host gets does not depend on how fast it reads. */
static void write_out(void)
{
    ssize_t n;
    size_t off = 0;
    while (off < out_len) {
        n = write(pty_fd, out_buf + off, out_len - off);
        if (n > 0) { off += (size_t)n; tx_total += (unsigned long long)n; continue; }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EAGAIN && lockstep_fd >= 0) {
            struct pollfd p = {pty_fd, POLLOUT, 0};
            if (poll(&p, 1, LOCKSTEP_WRITE_WAIT_MS) > 0) continue;
            fprintf(stderr, "avr-emulator: lockstep: nobody reads the pty; %zu bytes dropped\n",
                    out_len - off);
        }
        break;
    }
    out_len = 0;
}

/* Host -> our queue: whatever the pty has now; the number of bytes taken. */
static size_t read_in(void)
{
    ssize_t n;
    if (in_head > 0) {        /* keep the queue's free space at its end */
        memmove(in_queue, in_queue + in_head, in_len);
        in_head = 0;
    }
    if (in_len == sizeof in_queue) return 0;
    n = read(pty_fd, in_queue + in_len, sizeof in_queue - in_len);
    if (n <= 0) return 0;
    in_len += (size_t)n;
    return (size_t)n;
}

static void pump_pty(avr_irq_t *uart_in)
{
    write_out();
    read_in();
    /* simavr's UART delivers queued bytes one per frame time at the baud rate the firmware
     * programmed (UBRR0, U2X0): the wire's pace is modelled there, not here. */
    while (in_len && !uart_xoff && feed_allow) {
        avr_raise_irq(uart_in, in_queue[in_head++]);
        in_len--;
        if (feed_allow != SIZE_MAX) feed_allow--;
    }
}

/* ---- the emulation's steps ----------------------------------------------------------------- */
/* Exchange bytes with the pty every 100 us of AVR time: ~1 byte time at 115200 baud. */
static avr_cycle_count_t next_pump, pump_every;

static int cpu_ok(void) { return cpu_state != cpu_Done && cpu_state != cpu_Crashed; }

/* One instruction (or interrupt, or sleep to the next timer); the pty when due. 1 = pumped. */
static int step(avr_irq_t *uart_in)
{
    cpu_state = avr_run(avr);
    if (avr->cycle < next_pump) return 0;
    next_pump = avr->cycle + pump_every;
    pump_pty(uart_in);
    return 1;
}

/* ---- lockstep ------------------------------------------------------------------------------ */
/* The first cycle at or after `ms` ms (rounded up, so the AT reply's floor(cycle ms) is never
 * below the time asked for at a --freq that 1000 does not divide). */
static avr_cycle_count_t ms_cycles(unsigned long long ms)
{
    return (avr_cycle_count_t)((ms * (unsigned long long)avr->frequency + 999ULL) / 1000ULL);
}

/* The length of the first complete frame in the queue (through its 0x00 delimiter: the link's
 * COBS framing, docs/protocol.md), 0 if none; a full queue without one counts as one chunk. */
static size_t queued_frame(void)
{
    const uint8_t *d = memchr(in_queue + in_head, 0, in_len);
    if (d) return (size_t)(d - (in_queue + in_head)) + 1;
    return in_head + in_len == sizeof in_queue ? in_len : 0;
}

/* One frame that came while the clock stood: run until the UART has delivered all of it (our
 * queue's share and simavr's FIFO, which the firmware's read of UDR0 empties) and its
 * transmitter has then been idle lockstep_idle_ms (the firmware's answer is out). Frame by
 * frame, so the AVR time this takes depends on the bytes only, not on how the host's writes
 * were cut up or how late they came. */
static void lockstep_settle_one(avr_irq_t *uart_in, size_t frame_len)
{
    avr_cycle_count_t idle = ms_cycles(lockstep_idle_ms);
    avr_cycle_count_t give_up = avr->cycle + ms_cycles(LOCKSTEP_SETTLE_MAX_MS);
    avr_cycle_count_t delivered = avr->cycle, tx_idle;
    feed_allow = frame_len;
    pump_pty(uart_in);
    next_pump = avr->cycle + pump_every;
    while (!g_quit && cpu_ok()) {
        if (feed_allow > 0 || uart0->input.read != uart0->input.write) {
            delivered = avr->cycle;
        } else {
            tx_idle = last_tx_cycle + uart0->cycles_per_byte;   /* the last frame's stop bit */
            if (avr->cycle >= (delivered > tx_idle ? delivered : tx_idle) + idle) break;
        }
        if (avr->cycle >= give_up) {
            fprintf(stderr, "avr-emulator: lockstep: serial input not settled after %d ms of AVR"
                    " time; standing still anyway\n", LOCKSTEP_SETTLE_MAX_MS);
            break;
        }
        step(uart_in);
    }
    feed_allow = SIZE_MAX;
}

static void lockstep_settle(avr_irq_t *uart_in)
{
    size_t n;
    while ((n = queued_frame()) > 0 && !g_quit && cpu_ok()) lockstep_settle_one(uart_in, n);
}

/* "AT T TX": finish a limb update that is half written to the pins (its trace line is stamped
 * with its first pin change; <= BURST_US), then hand over every byte and trace line so far. */
static int lockstep_reply(avr_irq_t *uart_in)
{
    char line[64];
    int n;
    while (burst_open && !g_quit && cpu_ok()) step(uart_in);
    write_out();
    if (trace) fflush(trace);
    if (uart_log) fflush(uart_log);
    n = snprintf(line, sizeof line, "AT %llu %llu\n",
                 (unsigned long long)(avr->cycle * 1000ULL / avr->frequency), tx_total);
    return write(lockstep_fd, line, (size_t)n) == n ? 0 : -1;
}

/* One control line; -1 ends the program (a bad line, or the host gone). */
static int lockstep_command(const char *cmd, avr_irq_t *uart_in)
{
    unsigned long long t;
    char *end;
    if (!strncmp(cmd, "ADVANCE ", 8) && cmd[8] >= '0' && cmd[8] <= '9') {
        t = strtoull(cmd + 8, &end, 10);
        if (*end == '\0' && t <= 1000ULL * 1000 * 1000 * 1000) {
            avr_cycle_count_t target = ms_cycles(t);
            while (avr->cycle < target && !g_quit && cpu_ok()) step(uart_in);
            return cpu_ok() ? lockstep_reply(uart_in) : -1;
        }
    } else if (!strcmp(cmd, "NOW")) {
        read_in();
        lockstep_settle(uart_in);
        return cpu_ok() ? lockstep_reply(uart_in) : -1;
    }
    fprintf(stderr, "avr-emulator: lockstep: bad control line '%s' (want 'ADVANCE <ms>' or 'NOW')\n", cmd);
    return -1;
}

/* Serve the control channel until EOF on it, a bad line, a signal or a crash. While no command
 * runs the AVR stands still; serial input is taken first, so bytes the host wrote before its
 * next command are delivered at the time the clock stands at. */
static void lockstep_serve(avr_irq_t *uart_in)
{
    char buf[256];
    size_t len = 0;
    while (!g_quit && cpu_ok()) {
        struct pollfd p[2] = {{lockstep_fd, POLLIN, 0}, {pty_fd, POLLIN, 0}};
        char *nl;
        ssize_t n;
        /* Frames still queued (an ADVANCE ended while the UART's FIFO was full) settle now. */
        lockstep_settle(uart_in);
        if (poll(p, 2, -1) < 0) {
            if (errno == EINTR) continue;
            perror("avr-emulator: lockstep: poll");
            return;
        }
        if ((p[1].revents & POLLIN) && read_in() > 0) {
            lockstep_settle(uart_in);   /* the bytes of a frame not yet complete wait for it */
            continue;
        }
        if (!(p[0].revents & (POLLIN | POLLHUP | POLLERR))) continue;
        n = read(lockstep_fd, buf + len, sizeof buf - 1 - len);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return;           /* EOF: the host is done (as SIGTERM) */
        len += (size_t)n;
        buf[len] = '\0';
        while ((nl = strchr(buf, '\n')) != NULL) {
            *nl = '\0';
            if (nl > buf && nl[-1] == '\r') nl[-1] = '\0';
            if (lockstep_command(buf, uart_in) < 0) return;
            len -= (size_t)(nl + 1 - buf);
            memmove(buf, nl + 1, len + 1);
        }
        if (len == sizeof buf - 1) {
            fprintf(stderr, "avr-emulator: lockstep: control line longer than %zu bytes\n", len);
            return;
        }
    }
}

static double wall_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void usage(FILE *f)
{
    fprintf(f, "usage: avr-emulator FIRMWARE.elf [--mcu NAME] [--freq HZ] [--speed S|max]"
               " [--trace FILE] [--uart-log FILE] [--lockstep-fd N [--lockstep-idle-ms MS]]\n");
}

int main(int argc, char **argv)
{
    const char *elf = NULL, *mcu = "atmega328p", *trace_path = NULL, *uart_path = NULL;
    double speed = 1.0;   /* 0 = as fast as it goes */
    unsigned long freq = 16000000UL;
    elf_firmware_t fw;
    int i, slave_keep = -1;
    uint32_t flags = 0;
    struct sigaction sa;
    avr_irq_t *uart_in;
    double wall0;
    avr_io_t *io;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) { usage(stdout); return 0; }
        if (a[0] == '-' && a[1] == '-') {
            if (i + 1 >= argc) { fprintf(stderr, "avr-emulator: %s needs a value\n", a); return 2; }
            const char *v = argv[++i];
            char *end = NULL;
            if (!strcmp(a, "--mcu")) mcu = v;
            else if (!strcmp(a, "--trace")) trace_path = v;
            else if (!strcmp(a, "--uart-log")) uart_path = v;
            else if (!strcmp(a, "--freq")) {
                freq = strtoul(v, &end, 10);
                if (*end || freq < 1000000UL || freq > 32000000UL) {
                    fprintf(stderr, "avr-emulator: --freq must be an integer in Hz (1e6..32e6), got '%s'\n", v);
                    return 2;
                }
            } else if (!strcmp(a, "--speed")) {
                if (!strcmp(v, "max")) speed = 0;
                else {
                    speed = strtod(v, &end);
                    if (*end || !(speed > 0) || speed > 1e6) {
                        fprintf(stderr, "avr-emulator: --speed must be a number > 0 or 'max', got '%s'\n", v);
                        return 2;
                    }
                }
            } else if (!strcmp(a, "--lockstep-fd")) {
                long fd = strtol(v, &end, 10);
                if (*end || end == v || fd < 3 || fd > 65535 || fcntl((int)fd, F_GETFD) < 0) {
                    fprintf(stderr, "avr-emulator: --lockstep-fd must name an open descriptor >= 3"
                            " (one end of the host's socketpair), got '%s'\n", v);
                    return 2;
                }
                lockstep_fd = (int)fd;
            } else if (!strcmp(a, "--lockstep-idle-ms")) {
                lockstep_idle_ms = strtoul(v, &end, 10);
                if (*end || end == v || v[0] == '-' || lockstep_idle_ms < 1 || lockstep_idle_ms > 1000) {
                    fprintf(stderr, "avr-emulator: --lockstep-idle-ms must be an integer 1..1000, got '%s'\n", v);
                    return 2;
                }
            } else {
                fprintf(stderr, "avr-emulator: unknown option '%s'\n", a);
                usage(stderr);
                return 2;
            }
        } else if (!elf) {
            elf = a;
        } else {
            fprintf(stderr, "avr-emulator: one firmware file only, got '%s' and '%s'\n", elf, a);
            return 2;
        }
    }
    if (!elf) { usage(stderr); return 2; }
    if (access(elf, R_OK) != 0) {
        fprintf(stderr, "avr-emulator: cannot read firmware '%s': %s\n", elf, strerror(errno));
        return 2;
    }

    /* simavr prints progress ("Loaded ... .text") on stdout; the host reads our stdout for the
     * PTY line alone, so everything else goes to stderr. */
    fflush(stdout);
    announce_fd = dup(1);
    dup2(2, 1);

    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "avr-emulator: '%s' is not a readable AVR ELF file\n", elf);
        return 2;
    }
    avr = avr_make_mcu_by_name(mcu);
    if (!avr) { fprintf(stderr, "avr-emulator: simavr has no MCU '%s'\n", mcu); return 2; }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &fw);
    avr->frequency = (uint32_t)freq;   /* PlatformIO's ELF carries no .mmcu section */

    if (trace_path) {
        trace = fopen(trace_path, "w");
        if (!trace) {
            fprintf(stderr, "avr-emulator: cannot open trace file '%s': %s\n", trace_path, strerror(errno));
            return 1;
        }
        fprintf(trace, "# terresoro limb trace v1 (avr %s %lu Hz, ms from the cycle counter)\n", mcu, freq);
        for (i = 0; i < 4; i++) fprintf(trace, "0.0000 L %d C\n", i);  /* reset: all inputs, coast */
        fflush(trace);
    }
    if (uart_path) {
        uart_log = fopen(uart_path, "w");
        if (!uart_log) {
            fprintf(stderr, "avr-emulator: cannot open uart log '%s': %s\n", uart_path, strerror(errno));
            return 1;
        }
    }

    /* Limb 0 is on PD2/PD3, which are also INT0/INT1. In its default "strict" level-trigger mode
     * simavr re-checks a low INT pin on every cycle (even with the interrupt masked), which
     * made the emulation 3x slower; the firmware uses neither interrupt. */
    avr_extint_set_strict_lvl_trig(avr, 0, 0);
    avr_extint_set_strict_lvl_trig(avr, 1, 0);
    for (i = 0; i < 4; i++) {
        hook_pin(PIN_A[i], i, 0);
        hook_pin(PIN_B[i], i, 1);
    }
    /* No usleep while the firmware polls the UART, no echo of its output on our console. */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    for (io = avr->io_port; io; io = io->next)   /* simavr's UART0 module: its FIFO, byte time */
        if (io->irq_ioctl_get == AVR_IOCTL_UART_GETIRQ('0')) uart0 = (avr_uart_t *)io;
    if (!uart_in || !uart0) { fprintf(stderr, "avr-emulator: '%s' has no UART0\n", mcu); return 2; }
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, NULL);
    if (uart_log) {
        int io = AVR_DATA_TO_IO(UDR0_ADDR);
        udr_read_orig = avr->io[io].r.c;
        udr_read_param = avr->io[io].r.param;
        if (!udr_read_orig) { fprintf(stderr, "avr-emulator: no UART at UDR0 on '%s'\n", mcu); return 2; }
        avr->io[io].r.c = udr_read;
    }

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    pty_fd = pty_port_open("avr-emulator", &slave_keep, announce_fd);
    if (pty_fd < 0) return 1;

    pump_every = avr->frequency / 10000;
    wall0 = wall_s();
    if (lockstep_fd >= 0) {
        lockstep_serve(uart_in);
    } else {
        while (!g_quit && cpu_ok()) {
            if (!step(uart_in) || speed <= 0) continue;
            double ahead = (double)avr->cycle / avr->frequency / speed - (wall_s() - wall0);
            if (ahead > 0.002) usleep((useconds_t)(ahead * 1e6));   /* paced: wait for the wall */
        }
    }
    if (burst_open) burst_end(avr, avr->cycle, NULL);
    if (trace) fclose(trace);
    if (uart_log) fclose(uart_log);
    if (slave_keep >= 0) close(slave_keep);
    fprintf(stderr, "avr-emulator: %llu cycles (%.1f ms AVR time) in %.3f s wall\n",
            (unsigned long long)avr->cycle, cycle_ms(avr->cycle), wall_s() - wall0);
    if (cpu_state == cpu_Crashed) {
        fprintf(stderr, "avr-emulator: the AVR crashed at pc 0x%04x, cycle %llu\n", avr->pc,
                (unsigned long long)avr->cycle);
        return 3;
    }
    return 0;
}
