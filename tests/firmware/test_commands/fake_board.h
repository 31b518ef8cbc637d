// A fake board for the firmware unit tests: a clock the test moves by hand, the serial bytes
// the firmware writes, and every limb output change with its time. Frames to the firmware are
// built with a tiny protobuf writer of our own (not nanopb), so the tests also check that the
// firmware reads the wire format rather than just its own encoder's output.
// Shared by the suites in tests/firmware/test_*/ (header only: the suites hold only TESTs).
#ifndef TESTS_FIRMWARE_FAKE_BOARD_H
#define TESTS_FIRMWARE_FAKE_BOARD_H

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "cobs.h"
#include "crc16.h"
#include "firmware.h"
#include "pb_decode.h"
#include "terresoro.pb.h"

namespace fake {

struct LimbChange {
    uint8_t limb, drive;
    uint32_t t;
};

// ---- protobuf writer (wire format by hand) ---------------------------------------------------
struct Pb {
    std::vector<uint8_t> b;
    Pb &varint(uint64_t v) {
        do {
            uint8_t c = v & 0x7F;
            v >>= 7;
            b.push_back(c | (v ? 0x80 : 0));
        } while (v);
        return *this;
    }
    Pb &u32(int field, uint64_t v) { return varint((uint64_t)field << 3).varint(v); }
    Pb &bytes(int field, const std::vector<uint8_t> &d) {
        varint(((uint64_t)field << 3) | 2).varint(d.size());
        b.insert(b.end(), d.begin(), d.end());
        return *this;
    }
    Pb &str(int field, const std::string &s) { return bytes(field, std::vector<uint8_t>(s.begin(), s.end())); }
    Pb &msg(int field, const Pb &m) { return bytes(field, m.b); }
};

inline std::vector<uint8_t> frame_of(const std::vector<uint8_t> &msg) {
    std::vector<uint8_t> m = msg;
    uint16_t crc = crc16_ccitt_false(m.data(), m.size());
    m.push_back(crc & 0xFF);
    m.push_back(crc >> 8);
    std::vector<uint8_t> out(m.size() + m.size() / 254 + 2);
    size_t n = cobs_encode(m.data(), m.size(), out.data(), out.size());
    out.resize(n);
    out.push_back(0);
    return out;
}

typedef std::vector<std::pair<std::string, uint32_t>> Steps;

inline Pb envelope(uint32_t seq, int body_field, const Pb &body) {
    Pb e;
    if (seq) e.u32(1, seq);
    e.msg(body_field, body);
    return e;
}
inline Pb plan_msg(uint32_t seq, uint32_t plan_id, uint32_t mode, const Steps &steps) {
    Pb p;
    if (plan_id) p.u32(1, plan_id);
    if (mode) p.u32(2, mode);
    for (const auto &s : steps) p.msg(3, Pb().str(1, s.first).u32(2, s.second));
    return envelope(seq, 11, p);
}
inline Pb states_msg(uint32_t seq, uint32_t plan_id, uint32_t mode, const std::vector<uint8_t> &st) {
    Pb p;
    if (plan_id) p.u32(1, plan_id);
    if (mode) p.u32(2, mode);
    p.bytes(3, st);
    return envelope(seq, 12, p);
}
inline Pb empty_cmd(uint32_t seq, int field) { return envelope(seq, field, Pb()); }
inline Pb configure_msg(uint32_t seq, uint32_t wd) { return envelope(seq, 15, Pb().u32(1, wd)); }
enum { HELLO = 10, PLAN = 11, STATES = 12, STOP = 13, PING = 14, CONFIGURE = 15, GET_STATUS = 16,
       ACK = 20 };

// ---- a decoded reply or event ----------------------------------------------------------------
struct Msg {
    uint32_t seq;
    pb_size_t which;
    terresoro_Envelope env;
    std::vector<std::string> gait_names;  // Info.gaits
    bool is(pb_size_t tag) const { return which == tag; }
    const terresoro_Event &ev() const { return env.body.event; }
};

inline bool collect_gait(pb_istream_t *stream, const pb_field_t *, void **arg) {
    terresoro_GaitInfo gi = terresoro_GaitInfo_init_zero;
    if (!pb_decode(stream, terresoro_GaitInfo_fields, &gi)) return false;
    static_cast<std::vector<std::string> *>(*arg)->push_back(gi.name);
    return true;
}
inline bool set_info_cb(pb_istream_t *, const pb_field_t *field, void **arg) {
    if (field->tag == terresoro_Envelope_info_tag) {
        auto *info = static_cast<terresoro_Info *>(field->pData);
        info->gaits.funcs.decode = collect_gait;
        info->gaits.arg = *arg;
    }
    return true;
}

// ---- the board -----------------------------------------------------------------------------
struct Board {
    fw_hal_t hal;
    fw_t fw;
    uint32_t now = 1000;        // not 0: times must come from the clock, not from a reset
    std::vector<uint8_t> out;   // everything the firmware wrote, not yet parsed
    std::vector<uint8_t> raw;   // everything the firmware wrote since the last raw.clear()
    std::vector<Msg> msgs;      // parsed frames, in order
    std::vector<LimbChange> limbs;
    uint8_t drive[4] = {9, 9, 9, 9};
    int bad_frames_out = 0;     // frames from the firmware that failed CRC / decoding

    static uint32_t millis(void *c) { return static_cast<Board *>(c)->now; }
    static void write(void *c, const uint8_t *d, size_t n) {
        auto *b = static_cast<Board *>(c);
        b->out.insert(b->out.end(), d, d + n);
        b->raw.insert(b->raw.end(), d, d + n);
    }
    static void limb(void *c, uint8_t l, uint8_t d, uint32_t t) {
        auto *b = static_cast<Board *>(c);
        b->limbs.push_back({l, d, t});
        b->drive[l] = d;
    }

    explicit Board(uint32_t start = 1000) : now(start) {
        memset(&hal, 0, sizeof hal);
        hal.millis = millis;
        hal.write = write;
        hal.limb = limb;
        hal.ctx = this;
        fw_init(&fw, &hal, 1);
        parse();
    }

    void parse() {
        size_t start = 0;
        for (size_t i = 0; i < out.size(); i++) {
            if (out[i] != 0) continue;
            std::vector<uint8_t> f(out.begin() + start, out.begin() + i);
            start = i + 1;
            long n = cobs_decode_inplace(f.data(), f.size());
            if (n < 2 || crc16_ccitt_false(f.data(), n - 2) != (f[n - 2] | (f[n - 1] << 8))) {
                bad_frames_out++;
                continue;
            }
            Msg m;
            m.env = terresoro_Envelope_init_zero;
            m.env.cb_body.funcs.decode = set_info_cb;
            m.env.cb_body.arg = &m.gait_names;
            pb_istream_t is = pb_istream_from_buffer(f.data(), n - 2);
            if (!pb_decode(&is, terresoro_Envelope_fields, &m.env)) {
                bad_frames_out++;
                continue;
            }
            m.env.cb_body.arg = nullptr;
            m.seq = m.env.seq;
            m.which = m.env.which_body;
            msgs.push_back(m);
        }
        out.erase(out.begin(), out.begin() + start);
    }

    void send_bytes(const std::vector<uint8_t> &bytes) {
        fw_rx(&fw, bytes.data(), bytes.size());
        fw_poll(&fw);
        parse();
    }
    void send(const Pb &msg) { send_bytes(frame_of(msg.b)); }

    // Move the clock to t, polling every `step` ms on the way (a busy main loop).
    void run_until(uint32_t t, uint32_t step = 1) {
        while ((int32_t)(t - now) > 0) {
            now += ((int32_t)(t - now) < (int32_t)step) ? (t - now) : step;
            fw_poll(&fw);
        }
        parse();
    }
    void advance(uint32_t ms, uint32_t step = 1) { run_until(now + ms, step); }

    // Messages received since index `from`, of one kind.
    std::vector<Msg> take(pb_size_t tag, size_t from = 0) const {
        std::vector<Msg> r;
        for (size_t i = from; i < msgs.size(); i++)
            if (msgs[i].which == tag) r.push_back(msgs[i]);
        return r;
    }
    std::vector<terresoro_Event> events(terresoro_EventKind kind, size_t from = 0) const {
        std::vector<terresoro_Event> r;
        for (size_t i = from; i < msgs.size(); i++)
            if (msgs[i].which == terresoro_Envelope_event_tag && msgs[i].ev().kind == kind)
                r.push_back(msgs[i].ev());
        return r;
    }
    // The one reply to the last command: asserts there is exactly one since `from`.
    Msg reply_since(size_t from) const {
        std::vector<Msg> r;
        for (size_t i = from; i < msgs.size(); i++)
            if (msgs[i].which != terresoro_Envelope_event_tag) r.push_back(msgs[i]);
        EXPECT_EQ(r.size(), 1u) << "expected exactly one reply";
        if (r.empty()) {
            Msg none = Msg();
            return none;
        }
        return r.back();
    }
    // Send a command and return its one reply.
    Msg command(const Pb &msg) {
        size_t from = msgs.size();
        send(msg);
        return reply_since(from);
    }
};

inline void expect_ack(const Msg &m, uint32_t seq) {
    EXPECT_EQ(m.which, terresoro_Envelope_ack_tag);
    EXPECT_EQ(m.seq, seq);
}
inline void expect_nack(const Msg &m, uint32_t seq, terresoro_Error err, uint32_t detail) {
    EXPECT_EQ(m.which, terresoro_Envelope_nack_tag);
    EXPECT_EQ(m.seq, seq);
    if (m.which == terresoro_Envelope_nack_tag) {
        EXPECT_EQ(m.env.body.nack.error, err);
        EXPECT_EQ(m.env.body.nack.detail, detail);
    }
}

}  // namespace fake
#endif
