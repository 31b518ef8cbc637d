/* The gait table in flash. Implemented by the build-generated gait_table.c
 * (firmware/tools/gen_gait_table.py from the project's gait library file). */
#ifndef FW_GAITS_H
#define FW_GAITS_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define GAIT_NAME_MAX 8
#define GAIT_STATES_MAX 16

uint8_t gait_count(void);
uint32_t gait_library_hash(void);
uint8_t gait_len(uint8_t g);               /* 0 for an index out of range */
uint8_t gait_state(uint8_t g, uint8_t k);  /* k < gait_len(g) */
void gait_name(uint8_t g, char out[GAIT_NAME_MAX + 1]);
int gait_find(const char *name);           /* index, or -1; name NUL-terminated */

#ifdef __cplusplus
}
#endif
#endif
