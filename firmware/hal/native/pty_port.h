/* The serial port of a host-side firmware program: a raw pseudo-terminal at 115200 baud whose
 * slave path is announced as one line "PTY /dev/pts/N" on announce_fd. Shared by the native
 * program (firmware/hal/native/main.c) and the AVR emulator runner (tools/avr-emulator/), so
 * the host's NativeFirmware and AvrEmulator read the same announcement. POSIX only. */
#ifndef TSR_PTY_PORT_H
#define TSR_PTY_PORT_H

#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

/* The master descriptor (non-blocking), or -1 with a message naming `who` on stderr. One slave
 * descriptor is held open in *slave_keep: the raw line settings then persist, and a host closing
 * its side never makes the master report a hang-up. */
static inline int pty_port_open(const char *who, int *slave_keep, int announce_fd)
{
    struct termios t;
    char *name;
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) < 0 || unlockpt(m) < 0 || !(name = ptsname(m))) {
        fprintf(stderr, "%s: pty: ", who);
        perror(NULL);
        return -1;
    }
    *slave_keep = open(name, O_RDWR | O_NOCTTY);
    if (*slave_keep < 0) {
        fprintf(stderr, "%s: open pty slave: ", who);
        perror(NULL);
        return -1;
    }
    if (tcgetattr(*slave_keep, &t) == 0) {
        cfmakeraw(&t);
        cfsetispeed(&t, B115200);
        cfsetospeed(&t, B115200);
        tcsetattr(*slave_keep, TCSANOW, &t);
    }
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    dprintf(announce_fd, "PTY %s\n", name);
    return m;
}

#endif
