// libFuzzer entry point: the firmware core's receive path under the oracle of fuzz_firmware.h.
// Built and run by bench/fuzz_firmware.sh (clang-14 -fsanitize=fuzzer,address,undefined).
#include <cstdio>
#include <cstdlib>

#include "fuzz_firmware.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *error = tsr_fuzz::run_one(data, size);
    if (error) {
        fprintf(stderr, "fuzz_firmware: oracle failed: %s\n", error);
        abort(); /* libFuzzer saves the input as a crash */
    }
    return 0;
}
