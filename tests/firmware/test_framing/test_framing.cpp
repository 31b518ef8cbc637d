// Framing: CRC-16/CCITT-FALSE, COBS, the test vectors of docs/protocol.md, corruption,
// oversized frames, garbage and lone zeros between frames.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

#include "../test_commands/fake_board.h"

using namespace fake;

namespace {

std::vector<uint8_t> unhex(const std::string &h) {
    std::vector<uint8_t> out;
    for (size_t i = 0; i + 1 < h.size(); i += 2) out.push_back((uint8_t)strtoul(h.substr(i, 2).c_str(), nullptr, 16));
    return out;
}
std::string hex(const std::vector<uint8_t> &b) {
    static const char *d = "0123456789abcdef";
    std::string s;
    for (uint8_t c : b) { s += d[c >> 4]; s += d[c & 15]; }
    return s;
}

// The vectors of docs/protocol.md / docs/protocol-vectors.json: name, message, frame.
struct Vector { const char *name, *message_hex, *frame_hex; };
const Vector VECTORS[] = {
    {"hello", "08015200", "0408015203ee5e00"},
    {"plan_2step", "08025a1108071a060a02543110031a050a01521001",
     "1808025a1108071a060a02543110031a050a01521001af9600"},
    {"ack_2", "0802a20100", "050802a20103841e00"},
    {"event_state_entered", "ba0109080210e80718073002", "0fba0109080210e8071807300202d900"},
    {"states_append", "08036209080810031a03000f09", "0b08036209080810031a03050f095adb00"},
    {"nack_bad_crc", "aa01020801", "08aa010208019afc00"},
    {"stop", "08ac026a00", "0508ac026a03e43c00"},
    {"event_stopped_watchdog", "ba0110080610c0c407180720012802300d3802",
     "16ba0110080610c0c407180720012802300d3802cf0c00"},
};

std::string read_vectors_json() {
    std::vector<std::string> candidates;
    if (const char *d = getenv("TSR_PROJECT_DIR")) candidates.push_back(std::string(d) + "/docs/protocol-vectors.json");
    std::string f = __FILE__;
    size_t at = f.rfind("tests/firmware/");
    if (at != std::string::npos) candidates.push_back(f.substr(0, at) + "docs/protocol-vectors.json");
    candidates.push_back("docs/protocol-vectors.json");
    for (const auto &c : candidates) {
        std::ifstream in(c);
        if (in) {
            std::stringstream ss;
            ss << in.rdbuf();
            return ss.str();
        }
    }
    return "";
}

// The string value of `"key": "..."` in the JSON object that follows `"name": "<name>"`.
std::string json_field(const std::string &doc, const std::string &name, const std::string &key) {
    size_t at = doc.find("\"name\": \"" + name + "\"");
    if (at == std::string::npos) return "";
    size_t k = doc.find("\"" + key + "\": \"", at);
    if (k == std::string::npos) return "";
    k += key.size() + 5;
    return doc.substr(k, doc.find('"', k) - k);
}

std::vector<uint8_t> deframe(std::vector<uint8_t> f) {
    EXPECT_FALSE(f.empty());
    EXPECT_EQ(f.back(), 0);
    f.pop_back();
    long n = cobs_decode_inplace(f.data(), f.size());
    EXPECT_GE(n, 2);
    if (n < 2) return {};
    f.resize(n);
    uint16_t crc = crc16_ccitt_false(f.data(), n - 2);
    EXPECT_EQ(crc, f[n - 2] | (f[n - 1] << 8));
    f.resize(n - 2);
    return f;
}

}  // namespace

TEST(Crc16, CcittFalseCheckValue) {
    const char *s = "123456789";
    EXPECT_EQ(crc16_ccitt_false((const uint8_t *)s, 9), 0x29B1);
    EXPECT_EQ(crc16_ccitt_false(nullptr, 0), 0xFFFF);
}

TEST(Cobs, KnownEncodings) {
    struct { std::string in, out; } cases[] = {
        {"00", "0101"},
        {"0000", "010101"},
        {"11220033", "0311220233"},
        {"11223344", "0511223344"},
        {"11000000", "0211010101"},
        {"", "01"},
    };
    for (const auto &c : cases) {
        auto in = unhex(c.in);
        std::vector<uint8_t> out(in.size() + 4);
        size_t n = cobs_encode(in.data(), in.size(), out.data(), out.size());
        out.resize(n);
        EXPECT_EQ(hex(out), c.out) << c.in;
    }
    // 254 non-zero bytes fill one block exactly; 255 need a second block.
    std::vector<uint8_t> run(255);
    for (int i = 0; i < 255; i++) run[i] = (uint8_t)(i + 1);
    std::vector<uint8_t> out(300);
    EXPECT_EQ(cobs_encode(run.data(), 254, out.data(), out.size()), 255u);
    EXPECT_EQ(out[0], 0xFF);
    EXPECT_EQ(cobs_encode(run.data(), 255, out.data(), out.size()), 257u);
    EXPECT_EQ(out[255], 0x02);
    EXPECT_EQ(out[256], 0xFF);
}

TEST(Cobs, RoundTripAnyBytes) {
    std::mt19937 rng(1234);
    for (int len = 0; len < 800; len += (len < 520 ? 1 : 37)) {
        for (int density : {0, 3, 50, 256}) {
            std::vector<uint8_t> in(len);
            for (auto &c : in) c = (density && (int)(rng() % 256) < density) ? 0 : (uint8_t)(1 + rng() % 255);
            std::vector<uint8_t> enc(len + len / 254 + 2);
            size_t n = cobs_encode(in.data(), in.size(), enc.data(), enc.size());
            ASSERT_GT(n, 0u);
            ASSERT_LE(n, len + len / 254 + 1u);
            for (size_t i = 0; i < n; i++) ASSERT_NE(enc[i], 0) << "len " << len;
            long m = cobs_decode_inplace(enc.data(), n);
            ASSERT_EQ(m, len);
            enc.resize(m);
            ASSERT_EQ(enc, in) << "len " << len << " density " << density;
        }
    }
}

TEST(Cobs, RejectsInvalidBlocks) {
    auto bad1 = unhex("0511223300");  // a zero inside a block
    EXPECT_LT(cobs_decode_inplace(bad1.data(), bad1.size()), 0);
    auto bad2 = unhex("051122");      // a code that runs past the end
    EXPECT_LT(cobs_decode_inplace(bad2.data(), bad2.size()), 0);
}

TEST(Frame, RoundTripThroughTheFirmwareFramer) {
    std::mt19937 rng(99);
    for (int len = 0; len < 600; len += 7) {
        std::vector<uint8_t> msg(len);
        for (auto &c : msg) c = (uint8_t)(rng() % 4 == 0 ? 0 : rng());
        std::vector<uint8_t> f(len + 16);
        size_t n = fw_frame(msg.data(), msg.size(), f.data(), f.size());
        ASSERT_GT(n, 0u);
        f.resize(n);
        for (size_t i = 0; i + 1 < n; i++) ASSERT_NE(f[i], 0);
        EXPECT_EQ(deframe(f), msg);
        EXPECT_EQ(frame_of(msg), f);  // the test framer agrees with the firmware's
    }
}

TEST(Vectors, FramesMatchTheirMessages) {
    for (const auto &v : VECTORS) {
        auto msg = unhex(v.message_hex), frame = unhex(v.frame_hex);
        EXPECT_EQ(hex(frame_of(msg)), v.frame_hex) << v.name;
        EXPECT_EQ(hex(deframe(frame)), v.message_hex) << v.name;
    }
}

TEST(Vectors, SameAsInDocsProtocolVectorsJson) {
    std::string doc = read_vectors_json();
    ASSERT_FALSE(doc.empty()) << "docs/protocol-vectors.json not found (set TSR_PROJECT_DIR)";
    for (const auto &v : VECTORS) {
        EXPECT_EQ(json_field(doc, v.name, "frame_hex"), v.frame_hex) << v.name;
        EXPECT_EQ(json_field(doc, v.name, "message_hex"), v.message_hex) << v.name;
    }
}

TEST(Vectors, FirmwareProducesAndAcceptsThem) {
    Board b(1000);
    b.raw.clear();
    // plan_2step at firmware time 1000 -> exactly ack_2 then event_state_entered on the wire.
    b.send_bytes(unhex(VECTORS[1].frame_hex));
    EXPECT_EQ(hex(b.raw).substr(0, strlen(VECTORS[2].frame_hex) + strlen(VECTORS[3].frame_hex)),
              std::string(VECTORS[2].frame_hex) + VECTORS[3].frame_hex);
    // hello -> an Info reply with seq 1.
    size_t from = b.msgs.size();
    b.send_bytes(unhex(VECTORS[0].frame_hex));
    Msg r = b.reply_since(from);
    EXPECT_TRUE(r.is(terresoro_Envelope_info_tag));
    EXPECT_EQ(r.seq, 1u);
    // a frame with a broken CRC -> exactly nack_bad_crc.
    auto broken = unhex(VECTORS[0].frame_hex);
    broken[3] ^= 0x01;  // inside the message, not a COBS code byte
    b.raw.clear();
    b.send_bytes(broken);
    EXPECT_EQ(hex(b.raw), VECTORS[5].frame_hex);
    // states_append to plan 8 while plan 7 runs: a valid frame, rejected for its mode only.
    from = b.msgs.size();
    b.send_bytes(unhex(VECTORS[4].frame_hex));
    expect_nack(b.reply_since(from), 3, terresoro_Error_ERROR_BAD_MODE, 0);
    // stop -> Ack with seq 300.
    from = b.msgs.size();
    b.send_bytes(unhex(VECTORS[6].frame_hex));
    expect_ack(b.reply_since(from), 300);
    // the watchdog event decodes to what the vector says.
    auto m = deframe(unhex(VECTORS[7].frame_hex));
    terresoro_Envelope env = terresoro_Envelope_init_zero;
    pb_istream_t is = pb_istream_from_buffer(m.data(), m.size());
    ASSERT_TRUE(pb_decode(&is, terresoro_Envelope_fields, &env));
    ASSERT_EQ(env.which_body, terresoro_Envelope_event_tag);
    EXPECT_EQ(env.body.event.kind, terresoro_EventKind_EVENT_STOPPED);
    EXPECT_EQ(env.body.event.reason, terresoro_StopReason_STOP_WATCHDOG);
    EXPECT_EQ(env.body.event.time_ms, 123456u);
    EXPECT_EQ(env.body.event.state, 13u);
}

TEST(Corruption, EverySingleByteCorruptionOfAPlanFrameIsDetected) {
    const auto good = unhex(VECTORS[1].frame_hex);
    int cases = 0;
    for (size_t i = 0; i + 1 < good.size(); i++) {
        for (int v = 0; v < 256; v++) {
            if (v == good[i]) continue;
            auto bad = good;
            bad[i] = (uint8_t)v;
            Board b;
            size_t from = b.msgs.size();
            b.send_bytes(bad);
            b.send_bytes({0});  // in case the corruption made the frame look unfinished
            EXPECT_TRUE(b.take(terresoro_Envelope_ack_tag, from).empty()) << "byte " << i << " = " << v;
            EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from).empty())
                << "byte " << i << " = " << v;
            EXPECT_FALSE(b.take(terresoro_Envelope_nack_tag, from).empty()) << "byte " << i << " = " << v;
            cases++;
        }
    }
    EXPECT_EQ(cases, (int)(good.size() - 1) * 255);
}

TEST(Oversized, FrameLongerThanTheBufferIsDroppedAndCounted) {
    Board b;
    for (size_t len : {(size_t)TSR_RX_BUF + 1, (size_t)5000}) {
        size_t from = b.msgs.size();
        std::vector<uint8_t> big(len, 0x41);
        big.push_back(0);
        b.send_bytes(big);
        expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    }
    // Exactly the buffer's size is not too long (just not a valid frame).
    size_t from = b.msgs.size();
    std::vector<uint8_t> fits(TSR_RX_BUF, 0x41);
    fits.push_back(0);
    b.send_bytes(fits);
    Msg r = b.reply_since(from);
    EXPECT_TRUE(r.is(terresoro_Envelope_nack_tag));
    EXPECT_NE(r.env.body.nack.error, terresoro_Error_ERROR_FRAME_TOO_LONG);
    // The link still works, and the drops were counted.
    Msg st = b.command(empty_cmd(1, GET_STATUS));
    ASSERT_TRUE(st.is(terresoro_Envelope_status_tag));
    EXPECT_EQ(st.env.body.status.frames_too_long, 2u);
    EXPECT_EQ(b.bad_frames_out, 0);
}

TEST(Oversized, TheLargestPlanFits) {
    Board b;
    Steps full(TSR_MAX_STEPS, {"T1", 65535});
    Pb msg = plan_msg(4000000000u, 4000000000u, terresoro_Replace_REPLACE_AFTER_STEP, full);
    ASSERT_LE(msg.b.size(), (size_t)FW_MAX_PAYLOAD);
    expect_ack(b.command(msg), 4000000000u);
}

TEST(Garbage, LoneZerosAndGarbageBetweenFramesAreHarmless) {
    Board b;
    size_t from = b.msgs.size();
    b.send_bytes({0, 0, 0, 0});
    EXPECT_EQ(b.msgs.size(), from);  // lone zeros: no reply at all
    std::vector<uint8_t> stream = {0x13, 0x37, 0xde, 0xad, 0xbe, 0xef, 0};
    auto hello = frame_of(empty_cmd(1, HELLO).b);
    stream.insert(stream.end(), hello.begin(), hello.end());
    stream.insert(stream.end(), {0, 0, 0xFF, 0xFF, 0});
    auto ping = frame_of(empty_cmd(2, PING).b);
    stream.insert(stream.end(), {0});
    stream.insert(stream.end(), ping.begin(), ping.end());
    b.send_bytes(stream);
    auto nacks = b.take(terresoro_Envelope_nack_tag, from);
    ASSERT_EQ(nacks.size(), 2u);  // the two garbage runs, reported with seq 0
    for (const auto &n : nacks) EXPECT_EQ(n.seq, 0u);
    auto infos = b.take(terresoro_Envelope_info_tag, from);
    ASSERT_EQ(infos.size(), 1u);
    EXPECT_EQ(infos[0].seq, 1u);
    auto acks = b.take(terresoro_Envelope_ack_tag, from);
    ASSERT_EQ(acks.size(), 1u);
    EXPECT_EQ(acks[0].seq, 2u);
    // Bytes fed one at a time behave the same as one block.
    Board c;
    auto plan = frame_of(plan_msg(9, 1, 0, {{"R", 1}}).b);
    for (uint8_t byte : plan) c.send_bytes({byte});
    expect_ack(c.reply_since(1), 9);
}
