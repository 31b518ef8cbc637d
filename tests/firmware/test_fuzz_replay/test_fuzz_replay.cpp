// Replays the fuzzer's seed corpus and every input it ever crashed on (tests/fuzz/corpus/,
// tests/fuzz/regressions/) through the same harness and oracle as the libFuzzer target
// (tests/fuzz/fuzz_firmware.h), plus checks that the oracle itself catches what it claims to.
// Runs in `pio test -e native` and, with ASan + UBSan, in `pio test -e native_sanitize`.
#include <gtest/gtest.h>

#include <dirent.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>

#include "../../fuzz/fuzz_firmware.h"

namespace {

std::string fuzz_dir() {
    if (const char *d = getenv("TSR_PROJECT_DIR")) return std::string(d) + "/tests/fuzz/";
    std::string f = __FILE__;
    size_t at = f.rfind("tests/firmware/");
    return at == std::string::npos ? "tests/fuzz/" : f.substr(0, at) + "tests/fuzz/";
}

std::vector<std::string> files_in(const std::string &dir) {
    std::vector<std::string> names;
    if (DIR *d = opendir(dir.c_str())) {
        while (dirent *e = readdir(d))
            if (e->d_name[0] != '.' && std::string(e->d_name) != "README.md") names.push_back(dir + e->d_name);
        closedir(d);
    }
    return names;
}

std::vector<uint8_t> read_file(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

void replay(const std::string &dir, size_t at_least) {
    auto files = files_in(fuzz_dir() + dir);
    ASSERT_GE(files.size(), at_least) << "inputs missing in tests/fuzz/" << dir;
    for (const auto &f : files) {
        auto data = read_file(f);
        const char *error = tsr_fuzz::run_one(data.data(), data.size());
        EXPECT_EQ(error, nullptr) << f << ": " << error;
    }
}

std::vector<uint8_t> framed(const std::vector<uint8_t> &msg) {
    std::vector<uint8_t> f(msg.size() + 16);
    f.resize(fw_frame(msg.data(), msg.size(), f.data(), f.size()));
    return f;
}

}  // namespace

TEST(FuzzReplay, SeedCorpusPassesTheOracle) { replay("corpus/", 40); }

// Every input that ever found a bug (tests/fuzz/regressions/README.md says which and how):
// four so far. Fewer files means a lost regression, not a clean bill.
TEST(FuzzReplay, EveryRegressionInputPassesTheOracle) { replay("regressions/", 4); }

// UBSan finding (pio test -e native_sanitize): fw_frame memcpy'd from a NULL pointer for an
// empty message. Empty data must frame to CRC-only.
TEST(FuzzRegression, FrameOfEmptyMessageFromNull) {
    uint8_t out[8];
    size_t n = fw_frame(nullptr, 0, out, sizeof out);
    ASSERT_EQ(n, 4u);  // COBS(crc_lo crc_hi) + 0x00
    EXPECT_EQ(out[3], 0);
}

// The oracle must fail when what it checks is broken, or the replays above prove nothing.
TEST(FuzzOracle, CatchesCorruptedExecutorState) {
    tsr_fuzz::Board b;
    b.parse_output();
    b.check_state();
    ASSERT_EQ(b.error, nullptr);
    b.fw.exec.step_count = TSR_MAX_STEPS + 1;
    b.check_state();
    EXPECT_STREQ(b.error, "step queue out of range");
}

TEST(FuzzOracle, CatchesMissingReplyAndBadCounters) {
    tsr_fuzz::Board b;
    b.parse_output();
    bool pending = false;
    auto hello = framed({0x08, 0x01, 0x52, 0x00});
    tsr_fuzz::run_piece(b, hello.data(), hello.size(), pending);
    ASSERT_EQ(b.error, nullptr);
    EXPECT_EQ(b.replies, 1u);
    b.fw.counters.frames_ok += 1;  // a counter drifting from the frames really received
    b.check_state();
    EXPECT_STREQ(b.error, "frame counters do not add up to the frames received");
}

TEST(FuzzOracle, CatchesGarbageFromTheFirmware) {
    tsr_fuzz::Board b;
    b.parse_output();
    const uint8_t junk[] = {0x03, 0x11, 0x22, 0x00};  // COBS fine, CRC wrong
    tsr_fuzz::Board::write(&b, junk, sizeof junk);
    b.parse_output();
    EXPECT_STREQ(b.error, "firmware sent a bad CRC");
}

TEST(FuzzHarness, MessageModeReachesARunningPlan) {
    // byte0 = message mode, 448 ms steps; Hello then the plan_2step vector's message.
    std::vector<uint8_t> in = {0x80 | 28, 4, 0x08, 0x01, 0x52, 0x00};
    std::vector<uint8_t> plan = {0x08, 0x02, 0x5a, 0x11, 0x08, 0x07, 0x1a, 0x06, 0x0a, 0x02, 0x54, 0x31,
                                 0x10, 0x03, 0x1a, 0x05, 0x0a, 0x01, 0x52, 0x10, 0x01};
    in.push_back((uint8_t)plan.size());
    in.insert(in.end(), plan.begin(), plan.end());
    EXPECT_EQ(tsr_fuzz::run_one(in.data(), in.size()), nullptr);
    tsr_fuzz::Board b;  // the same by hand: the plan runs after its Ack
    b.parse_output();
    bool pending = false;
    auto f = framed(plan);
    tsr_fuzz::run_piece(b, f.data(), f.size(), pending);
    b.poll_to(b.now + 10);
    EXPECT_EQ(b.fw.exec.run, RUN_KIND_GAITS);
    EXPECT_EQ(b.fw.exec.plan_id, 7u);
    EXPECT_EQ(b.error, nullptr);
}

TEST(FuzzOracle, CatchesAStateThatIsNotTheGaits) {
    tsr_fuzz::Board b;
    b.parse_output();
    bool pending = false;
    // seq 2, plan 7: T1 x 2
    std::vector<uint8_t> plan = {0x08, 0x02, 0x5a, 0x0a, 0x08, 0x07, 0x1a, 0x06, 0x0a, 0x02, 0x54, 0x31, 0x10, 0x02};
    auto f = framed(plan);
    tsr_fuzz::run_piece(b, f.data(), f.size(), pending);
    b.poll_to(b.now + 10);
    ASSERT_EQ(b.fw.exec.run, RUN_KIND_GAITS);
    ASSERT_EQ(b.error, nullptr);
    b.fw.exec.state ^= 0x01;  // a state the running gait does not have at this position
    b.check_state();
    EXPECT_STREQ(b.error, "current state is not its gait's state at its position");
}
