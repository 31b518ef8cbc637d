/* Build-time settings. Every value can be overridden per board with -D flags
 * (platformio.ini build_flags); the defaults are the authors' robot. */
#ifndef FW_CONFIG_H
#define FW_CONFIG_H

#ifndef FW_BOARD
#define FW_BOARD "native"          /* reported in Info.board (at most 11 characters) */
#endif
#ifndef FW_VERSION
#define FW_VERSION "0.1.0"         /* reported in Info.firmware_version */
#endif

/* H-bridge pins per limb: A high + B low = forward (curl), A low + B high = reverse. */
#ifndef FW_LIMB0_PIN_A
#define FW_LIMB0_PIN_A 2
#endif
#ifndef FW_LIMB0_PIN_B
#define FW_LIMB0_PIN_B 3
#endif
#ifndef FW_LIMB1_PIN_A
#define FW_LIMB1_PIN_A 5
#endif
#ifndef FW_LIMB1_PIN_B
#define FW_LIMB1_PIN_B 6
#endif
#ifndef FW_LIMB2_PIN_A
#define FW_LIMB2_PIN_A 9
#endif
#ifndef FW_LIMB2_PIN_B
#define FW_LIMB2_PIN_B 10
#endif
#ifndef FW_LIMB3_PIN_A
#define FW_LIMB3_PIN_A 11
#endif
#ifndef FW_LIMB3_PIN_B
#define FW_LIMB3_PIN_B 12
#endif

#ifndef FW_TRANSITION_MS
#define FW_TRANSITION_MS 450       /* each state lasts this long from the start of its transition */
#endif
#ifndef FW_UNSPOOL_MS
#define FW_UNSPOOL_MS 50           /* a released limb is driven in reverse this long, then coasted */
#endif
#ifndef FW_BAUD
#define FW_BAUD 115200
#endif
#ifndef FW_WATCHDOG_MS
#define FW_WATCHDOG_MS 0           /* host watchdog at power-up; 0 = off (Configure sets it) */
#endif

/* Capacities (reported in Info). */
#ifndef FW_MAX_STEPS
#define FW_MAX_STEPS 32            /* plan queue depth, steps {gait, cycles} */
#endif
#ifndef FW_MAX_STATES
#define FW_MAX_STATES 128          /* ad-hoc state buffer; the host streams longer sequences */
#endif
#ifndef FW_CHUNK_STATES
#define FW_CHUNK_STATES 64         /* states in one StateSequence frame (proto options max_size) */
#endif
#ifndef FW_RX_BUF
#ifdef __AVR__
#define FW_RX_BUF 300              /* bytes of one encoded frame (COBS, without the 0x00) */
#else
#define FW_RX_BUF 1024
#endif
#endif

#endif
