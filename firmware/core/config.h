/* Build-time settings. Every value can be overridden per board with -D flags
 * (platformio.ini build_flags); the defaults are the authors' robot. */
#ifndef FW_CONFIG_H
#define FW_CONFIG_H

#ifndef TSR_BOARD_NAME
#define TSR_BOARD_NAME "native"          /* reported in Info.board (at most 11 characters) */
#endif
#ifndef TSR_VERSION
#define TSR_VERSION "0.1.0"         /* reported in Info.firmware_version */
#endif

/* H-bridge pins per limb: A high + B low = forward (curl), A low + B high = reverse. */
#ifndef TSR_LIMB0_A
#define TSR_LIMB0_A 2
#endif
#ifndef TSR_LIMB0_B
#define TSR_LIMB0_B 3
#endif
#ifndef TSR_LIMB1_A
#define TSR_LIMB1_A 5
#endif
#ifndef TSR_LIMB1_B
#define TSR_LIMB1_B 6
#endif
#ifndef TSR_LIMB2_A
#define TSR_LIMB2_A 9
#endif
#ifndef TSR_LIMB2_B
#define TSR_LIMB2_B 10
#endif
#ifndef TSR_LIMB3_A
#define TSR_LIMB3_A 11
#endif
#ifndef TSR_LIMB3_B
#define TSR_LIMB3_B 12
#endif

#ifndef TSR_TRANSITION_MS
#define TSR_TRANSITION_MS 450       /* each state lasts this long from the start of its transition */
#endif
#ifndef TSR_UNSPOOL_MS
#define TSR_UNSPOOL_MS 50           /* a released limb is driven in reverse this long, then coasted */
#endif
#ifndef TSR_BAUD
#define TSR_BAUD 115200
#endif
#ifndef TSR_WATCHDOG_MS
#define TSR_WATCHDOG_MS 0           /* host watchdog at power-up; 0 = off. Boards: 3000 (platformio.ini) */
#endif

/* Capacities (reported in Info). */
#ifndef TSR_MAX_STEPS
#define TSR_MAX_STEPS 32            /* plan queue depth, steps {gait, cycles} */
#endif
#ifndef TSR_MAX_STATES
#define TSR_MAX_STATES 128          /* ad-hoc state buffer; the host streams longer sequences */
#endif
#ifndef TSR_CHUNK_STATES
#define TSR_CHUNK_STATES 64         /* states in one StateSequence frame (proto options max_size) */
#endif
#ifndef TSR_RX_BUF
#ifdef __AVR__
#define TSR_RX_BUF 300              /* bytes of one encoded frame (COBS, without the 0x00) */
#else
#define TSR_RX_BUF 1024
#endif
#endif

/* Keeps a function with a large frame out of its callers, so its stack is given back before
 * they go deeper (the Uno has 2 KB of RAM). */
#if defined(__GNUC__)
#define FW_NOINLINE __attribute__((noinline))
#else
#define FW_NOINLINE
#endif

#endif
