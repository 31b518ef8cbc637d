// Native cost of handling one full plan frame: COBS decode, CRC check, both protobuf passes
// (validate, then write into the queue), the Ack and the events the new plan causes, encoded
// and framed into a null sink. Baselines in the same run, on the same frame bytes:
//   memcpy    - copying the frame (the floor of touching every byte once)
//   cobs+crc  - the framing layer alone (COBS decode in place + CRC-16 check)
// Built and run by bench/firmware_frame_cost.sh; prints ns per frame and ratios.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

extern "C" {
#include "cobs.h"
#include "crc16.h"
#include "firmware.h"
}

namespace {

uint32_t g_now = 1000;
size_t g_written = 0;
uint32_t hal_millis(void *) { return g_now; }
void hal_write(void *, const uint8_t *, size_t n) { g_written += n; }
void hal_limb(void *, uint8_t, uint8_t, uint32_t) {}

struct Pb {
    std::vector<uint8_t> b;
    void varint(uint32_t v) {
        do { uint8_t c = v & 0x7F; v >>= 7; b.push_back(c | (v ? 0x80 : 0)); } while (v);
    }
    void u32(int f, uint32_t v) { varint((uint32_t)f << 3); varint(v); }
    void bytes(int f, const std::vector<uint8_t> &d) {
        varint(((uint32_t)f << 3) | 2); varint((uint32_t)d.size()); b.insert(b.end(), d.begin(), d.end());
    }
};

// Envelope{seq, plan{plan_id, REPLACE_NOW, 32 x {gait, cycles}}}: the largest plan the queue holds.
std::vector<uint8_t> full_plan_frame(uint32_t seq) {
    static const char *names[] = {"R", "T1", "T2", "T3", "T4"};
    Pb plan;
    plan.u32(1, 12345);
    for (int i = 0; i < TSR_MAX_STEPS; i++) {
        Pb step;
        const char *n = names[i % 5];
        step.bytes(1, std::vector<uint8_t>(n, n + strlen(n)));
        step.u32(2, 1 + i * 37 % 200);
        plan.bytes(3, step.b);
    }
    Pb env;
    env.u32(1, seq);
    env.bytes(11, plan.b);
    std::vector<uint8_t> out(env.b.size() + 16);
    size_t n = fw_frame(env.b.data(), env.b.size(), out.data(), out.size());
    out.resize(n);
    return out;
}

template <class F>
double best_ns_per_op(F f, int ops, int repeats) {
    double best = 1e30;
    for (int r = 0; r < repeats; r++) {
        auto t0 = std::chrono::steady_clock::now();
        for (int i = 0; i < ops; i++) f(i);
        auto t1 = std::chrono::steady_clock::now();
        double ns = std::chrono::duration<double, std::nano>(t1 - t0).count() / ops;
        if (ns < best) best = ns;
    }
    return best;
}

}  // namespace

int main(int argc, char **argv) {
    const int ops = argc > 1 ? atoi(argv[1]) : 20000;
    const int repeats = 5;
    static fw_t fw;
    fw_hal_t hal = {hal_millis, hal_write, hal_limb, nullptr, nullptr, nullptr};
    fw_init(&fw, &hal, 1);

    // Distinct seqs so no frame is taken for a resend; built before timing.
    std::vector<std::vector<uint8_t>> frames;
    for (int i = 0; i < 64; i++) frames.push_back(full_plan_frame(1000 + i));
    const size_t len = frames[0].size();
    std::vector<uint8_t> scratch(len);
    volatile uint32_t sink = 0;

    double t_memcpy = best_ns_per_op([&](int i) {
        memcpy(scratch.data(), frames[i & 63].data(), len);
        sink += scratch[len / 2];
    }, ops, repeats);

    double t_framing = best_ns_per_op([&](int i) {
        memcpy(scratch.data(), frames[i & 63].data(), len);
        long n = cobs_decode_inplace(scratch.data(), len - 1);
        sink += crc16_ccitt_false(scratch.data(), (size_t)n - 2) == (scratch[n - 2] | (scratch[n - 1] << 8));
    }, ops, repeats);

    uint32_t seq = 1;
    double t_full = best_ns_per_op([&](int) {
        // Fresh seq each time (a repeated seq would only resend the Ack).
        std::vector<uint8_t> &f = frames[seq++ & 63];
        fw.last_seq = 0;
        fw_rx(&fw, f.data(), f.size());
    }, ops, repeats);

    if (fw.exec.run != RUN_KIND_GAITS || fw.exec.step_count != TSR_MAX_STEPS) {
        fprintf(stderr, "firmware_frame_cost: the plan was not accepted (run %d, %d steps)\n",
                fw.exec.run, fw.exec.step_count);
        return 1;
    }
    printf("frame: Plan of %d steps, %zu bytes on the wire; best of %d x %d frames\n",
           TSR_MAX_STEPS, len, repeats, ops);
    printf("%-52s %10s %10s\n", "", "ns/frame", "ratio");
    printf("%-52s %10.1f %10.2f\n", "memcpy of the frame (baseline)", t_memcpy, 1.0);
    printf("%-52s %10.1f %10.2f\n", "COBS decode + CRC-16 check", t_framing, t_framing / t_memcpy);
    printf("%-52s %10.1f %10.2f\n", "full handling (decode+validate+commit+Ack+events)", t_full, t_full / t_memcpy);
    printf("full / framing alone: %.2f\n", t_full / t_framing);
    printf("(%u bytes of replies and events written; sink %u)\n", (unsigned)g_written, (unsigned)sink);
    return 0;
}
