// The firmware core driven by arbitrary bytes, with an oracle that checks, after every frame and
// every clock step, what must stay true whatever arrives on the line. Header only, so the same
// code is the libFuzzer target (tests/fuzz/fuzz_firmware.cpp, built by bench/fuzz_firmware.sh
// with clang-14 + ASan + UBSan) and the replay of the seed corpus and of every crashing input
// ever found (tests/firmware/test_fuzz_replay, run by `pio test -e native` and `-e native_sanitize`).
//
// One input = one power-up of the firmware. Byte 0: bits 0..6 the clock step (after each
// piece of line the firmware clock moves on by (byte0 & 0x7F) * 16 ms, 0 .. 2032 ms, polled in
// two halves); bit 7 the mode of the rest:
//   0  raw line: the bytes as they arrive, cut after every 0x00 (each cut is one fw_rx call)
//   1  messages: [length][length bytes]..., each framed (CRC-16 + COBS + 0x00) by the harness,
//      so the fuzzer explores the protobuf decoder and the commands without having to
//      rediscover the CRC for every mutation
// then 12 s of idle line, polled every 50 ms (plans finish, the watchdog fires).
//
// The oracle (a failure names the first thing that broke):
//   - every byte the firmware writes parses: COBS frames, CRC-16, a well-formed Envelope whose
//     body is a reply (Ack, Nack, Info, Status) or an Event (seq 0); no internal fault counted
//   - exactly one reply per non-empty frame received, none for a lone 0x00 or a partial frame
//   - frames_ok + frames_bad_crc + frames_undecodable + frames_too_long = frames received
//   - the executor's queues stay within their capacities, every queued step names a library
//     gait with cycles >= 1, the state is 4 bits and, while gaits run, the state of the running
//     gait at its position; an idle robot has no limb curled
//   - each limb's output is a valid drive, its changes are in time order and never in the
//     future, and a limb is driven forward exactly while its bit of the current state is set
//   - event times never go backwards
#ifndef TESTS_FUZZ_FUZZ_FIRMWARE_H
#define TESTS_FUZZ_FUZZ_FIRMWARE_H

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "cobs.h"
#include "crc16.h"
#include "firmware.h"
#include "gaits.h"
#include "pb_decode.h"
#include "terresoro.pb.h"

namespace tsr_fuzz {

struct Board {
    fw_hal_t hal;
    fw_t fw;
    uint32_t now = 5000;
    std::vector<uint8_t> out;     // firmware output not yet parsed
    uint8_t drive[FW_LIMBS] = {0, 0, 0, 0};
    uint32_t limb_t[FW_LIMBS] = {0, 0, 0, 0};
    const char *error = nullptr;  // first oracle failure
    uint32_t replies = 0;         // replies parsed so far
    uint32_t frames_in = 0;       // non-empty frames delivered so far
    uint32_t last_event_t = 0;
    bool any_event = false;

    void fail(const char *what) {
        if (!error) error = what;
    }

    static uint32_t millis(void *c) { return static_cast<Board *>(c)->now; }
    static void write(void *c, const uint8_t *d, size_t n) {
        auto *b = static_cast<Board *>(c);
        b->out.insert(b->out.end(), d, d + n);
    }
    static void limb(void *c, uint8_t l, uint8_t d, uint32_t t) {
        auto *b = static_cast<Board *>(c);
        if (l >= FW_LIMBS) { b->fail("limb index out of range"); return; }
        if (d > LIMB_REVERSE) b->fail("limb drive value out of range");
        if ((int32_t)(t - b->now) > 0) b->fail("limb change scheduled in the future");
        if ((int32_t)(t - b->limb_t[l]) < 0) b->fail("limb changes out of time order");
        b->drive[l] = d;
        b->limb_t[l] = t;
    }

    Board() {
        memset(&hal, 0, sizeof hal);
        hal.millis = millis;
        hal.write = write;
        hal.limb = limb;
        hal.ctx = this;
        for (uint32_t &t : limb_t) t = now;
        fw_init(&fw, &hal, 1);
    }

    // Parse every complete frame the firmware wrote.
    void parse_output() {
        size_t start = 0;
        for (size_t i = 0; i < out.size(); i++) {
            if (out[i] != 0) continue;
            std::vector<uint8_t> f(out.begin() + (long)start, out.begin() + (long)i);
            start = i + 1;
            long n = cobs_decode_inplace(f.data(), f.size());
            if (n < 2) { fail("firmware sent a frame that is not COBS or too short"); continue; }
            uint16_t crc = (uint16_t)(f[(size_t)n - 2] | (f[(size_t)n - 1] << 8));
            if (crc != crc16_ccitt_false(f.data(), (size_t)n - 2)) { fail("firmware sent a bad CRC"); continue; }
            // Decoded by nanopb as the host's protobuf would: the Event in full; Info.gaits, a
            // callback field, skipped.
            terresoro_Envelope env = terresoro_Envelope_init_zero;
            pb_istream_t is = pb_istream_from_buffer(f.data(), (size_t)n - 2);
            if (!pb_decode(&is, terresoro_Envelope_fields, &env)) { fail("firmware sent a malformed Envelope"); continue; }
            pb_size_t body = env.which_body;
            if (body == terresoro_Envelope_event_tag) {
                if (env.seq != 0) fail("firmware sent an event with a seq");
                check_event(env.body.event);
            } else if (body == terresoro_Envelope_ack_tag || body == terresoro_Envelope_nack_tag ||
                       body == terresoro_Envelope_info_tag || body == terresoro_Envelope_status_tag) {
                replies++;
            } else {
                fail("firmware sent an Envelope with no reply or event body");
            }
        }
        out.erase(out.begin(), out.begin() + (long)start);
    }

    void check_event(const terresoro_Event &ev) {
        uint32_t t = ev.time_ms;
        if (ev.state > 15) fail("event with a state above 15");
        if (any_event && (int32_t)(t - last_event_t) < 0) fail("event times went backwards");
        any_event = true;
        last_event_t = t;
    }

    void check_state() {
        const exec_t &e = fw.exec;
        const fw_counters_t &c = fw.counters;
        if (fw.rx.len > TSR_RX_BUF) fail("receive length past the buffer");
        if (fw.faults != 0) fail("the firmware counted an internal fault");
        if (c.frames_ok + c.frames_bad_crc + c.frames_undecodable + c.frames_too_long != frames_in)
            fail("frame counters do not add up to the frames received");
        if (e.run > RUN_KIND_STATES) fail("run kind out of range");
        if (e.step_count > TSR_MAX_STEPS || e.step_head >= TSR_MAX_STEPS) fail("step queue out of range");
        if (e.st_count > TSR_MAX_STATES || e.st_head >= TSR_MAX_STATES) fail("state buffer out of range");
        if (e.state > 15) fail("current state above 15");
        for (uint8_t i = 0; i < e.step_count; i++) {
            const exec_step_t &s = e.steps[(e.step_head + i) % TSR_MAX_STEPS];
            if (s.gait >= gait_count()) fail("queued step with no such gait");
            if (s.cycles == 0) fail("queued step with 0 cycles");
        }
        if (e.run == RUN_KIND_GAITS) {
            if (e.step_count == 0) fail("running gaits with an empty queue");
            else if (e.state_pos >= gait_len(e.steps[e.step_head].gait)) fail("state position past its gait");
            else if (e.state != gait_state(e.steps[e.step_head].gait, e.state_pos))
                fail("current state is not its gait's state at its position");
        }
        if (e.run == RUN_KIND_IDLE && e.state != 0) fail("idle with a curled state");
        for (uint8_t i = 0; i < FW_LIMBS; i++) {
            bool curled = (e.limbs.curled & LIMB_BIT(i)) != 0;
            if (curled != (drive[i] == LIMB_FORWARD)) fail("limb output disagrees with the curl state");
        }
        if ((e.limbs.curled & 0x0F) != e.state) fail("limb outputs hold another state than the executor's");
    }

    void poll_to(uint32_t t) {
        now = t;
        fw_poll(&fw);
        parse_output();
        check_state();
    }
};

// Counts the frames a piece of line completes: a 0x00 ends a frame when bytes came before it
// (in this piece or earlier ones).
inline uint32_t run_piece(Board &b, const uint8_t *p, size_t n, bool &pending_bytes) {
    uint32_t frames = 0;
    for (size_t i = 0; i < n; i++) {
        if (p[i] == 0) {
            if (pending_bytes) frames++;
            pending_bytes = false;
        } else {
            pending_bytes = true;
        }
    }
    uint32_t before = b.replies;
    b.frames_in += frames;
    fw_rx(&b.fw, p, n);
    b.parse_output();
    if (b.replies - before != frames) b.fail("not exactly one reply per frame received");
    b.check_state();
    return frames;
}

// Run one input; nullptr if every check held, else what failed first.
inline const char *run_one(const uint8_t *data, size_t size) {
    Board b;
    b.parse_output();
    if (size == 0) return b.error;
    uint32_t step = (uint32_t)(data[0] & 0x7F) * 16;
    bool pending = false;
    size_t i = 1;
    if (data[0] & 0x80) {
        while (i < size && !b.error) {
            size_t n = data[i++];
            if (n > size - i) n = size - i;
            // Each message in a buffer of its own size, the way the host's tools and tests
            // hand one to fw_frame (a std::vector): a read past its end is an ASan report, and
            // an empty message comes as a NULL pointer, the case UBSan found in fw_frame
            // (docs/robustness.md, Finding 1; tests/fuzz/regressions/).
            std::vector<uint8_t> msg(data + i, data + i + n);
            std::vector<uint8_t> f(n + n / 254 + 8);
            f.resize(fw_frame(msg.data(), n, f.data(), f.size()));
            run_piece(b, f.data(), f.size(), pending);
            b.poll_to(b.now + step / 2);
            b.poll_to(b.now + (step - step / 2));
            i += n;
        }
    }
    while (i < size && !b.error) {
        size_t j = i;
        while (j < size && data[j] != 0) j++;
        if (j < size) j++; /* include the 0x00 */
        run_piece(b, data + i, j - i, pending);
        b.poll_to(b.now + step / 2);
        b.poll_to(b.now + (step - step / 2));
        i = j;
    }
    for (int k = 0; k < 240 && !b.error; k++) b.poll_to(b.now + 50);
    return b.error;
}

}  // namespace tsr_fuzz

#endif
