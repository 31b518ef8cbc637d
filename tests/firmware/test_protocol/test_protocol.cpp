// The behaviours docs/protocol.md pins down for a client written from it alone (one test per
// point of the document): frame limit, invalid COBS vs bad CRC, counters, resend memory, seq,
// event times without a schedule, the watchdog's moment, empty plans, state sequences replaced
// or done, Status.queued's bound, cycles and mode ranges. Expected values come from the
// document's rules, not from the firmware's code.
#include "../test_commands/fake_board.h"

using namespace fake;

namespace {
const uint32_t T = TSR_TRANSITION_MS;

// A Ping envelope (seq) padded with an unknown length-delimited field 99 to exactly `len`
// message bytes, the padding all `fill`.
std::vector<uint8_t> ping_of_length(uint32_t seq, size_t len, uint8_t fill) {
    for (size_t pad = 0; pad <= len; pad++) {
        Pb e;
        e.u32(1, seq);
        e.bytes(99, std::vector<uint8_t>(pad, fill));
        e.msg(PING, Pb());
        if (e.b.size() == len) return e.b;
    }
    ADD_FAILURE() << "no padding gives " << len << " bytes";
    return {};
}

// COBS of message + CRC, without the closing 0x00 (to cut it by hand).
std::vector<uint8_t> encoded(const std::vector<uint8_t> &msg) {
    std::vector<uint8_t> f = frame_of(msg);
    f.pop_back();
    return f;
}

std::vector<uint8_t> with_delimiter(std::vector<uint8_t> b) {
    b.push_back(0);
    return b;
}

const terresoro_Status &status_of(const Msg &m) { return m.env.body.status; }

}  // namespace

// "Frame limit": the limit is on the message, whatever its bytes; the delimiter is not counted.
TEST(FrameLimit, MaxFrameBytesAcceptedOneMoreRefusedEvenIfMostlyZeros) {
    Board b;
    Msg info = b.command(empty_cmd(1, HELLO));
    const uint32_t max_frame = info.env.body.info.max_frame;
    ASSERT_EQ(max_frame, (uint32_t)(TSR_RX_BUF - 2 - (TSR_RX_BUF + 253) / 254));

    auto biggest = ping_of_length(2, max_frame, 0x55);   // no zeros: the longest encoding
    std::vector<uint8_t> f = frame_of(biggest);
    EXPECT_LE(f.size(), (size_t)TSR_RX_BUF + 1);          // fits, delimiter included
    expect_ack(b.command(Pb{biggest}), 2);

    auto zeros = ping_of_length(3, max_frame + 1, 0x00); // zeros: less COBS overhead, fits the buffer
    EXPECT_LT(frame_of(zeros).size(), (size_t)TSR_RX_BUF);
    size_t from = b.msgs.size();
    b.send(Pb{zeros});
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    Msg st = b.command(empty_cmd(4, GET_STATUS));
    EXPECT_EQ(status_of(st).frames_too_long, 1u);
}

// "Checks, in order": a cut frame is undecodable when a code byte promises more than is left,
// a bad CRC when the cut falls at a block boundary.
TEST(Framing, ACutFrameIsUndecodableOrBadCrcByWhereItIsCut) {
    Board b;
    // seq 1, Ping: 08 01 72 00 + CRC; COBS blocks: [04 08 01 72] [.. CRC ..]
    std::vector<uint8_t> enc = encoded(empty_cmd(1, PING).b);
    ASSERT_EQ(enc[0], 0x04);
    size_t from = b.msgs.size();
    b.send_bytes(with_delimiter(std::vector<uint8_t>(enc.begin(), enc.begin() + 3)));  // inside block 1
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    from = b.msgs.size();
    b.send_bytes(with_delimiter(std::vector<uint8_t>(enc.begin(), enc.begin() + 4)));  // at its end
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_BAD_CRC, 0);
    Msg st = b.command(empty_cmd(2, GET_STATUS));
    EXPECT_EQ(status_of(st).frames_undecodable, 1u);
    EXPECT_EQ(status_of(st).frames_bad_crc, 1u);
}

// "Link counters": every non-empty frame in exactly one counter; frames_ok whatever the reply.
TEST(Counters, EveryFrameIsCountedOnceAndFramesOkWhateverItsReply) {
    Board b;
    auto plan = plan_msg(1, 1, 0, {{"R", 20}});
    expect_ack(b.command(plan), 1);                                   // ok: Ack
    b.send(plan);                                                     // ok: a resend
    b.send(plan_msg(2, 2, 0, {{"NOPE", 1}}));                         // ok: content Nack
    b.send(empty_cmd(0, PING));                                       // ok: not a command
    b.send(plan_msg(3, 2, 9, {{"R", 1}}));                            // ok: bad mode
    std::vector<uint8_t> bad = encoded(empty_cmd(4, PING).b);
    bad[1] ^= 0x01;
    b.send_bytes(with_delimiter(bad));                                // bad CRC
    b.send_bytes({0x05, 0x11, 0x00});                                 // undecodable: COBS
    b.send(Pb{{0x08, 0x05, 0x72}});                                   // undecodable: protobuf
    b.send_bytes(with_delimiter(std::vector<uint8_t>(TSR_RX_BUF + 1, 0x41)));  // too long: buffer
    b.send(Pb{ping_of_length(6, FW_MAX_PAYLOAD + 1, 0)});             // too long: message
    b.send_bytes({0x00, 0x00});                                       // lone delimiters: nothing
    Msg st = b.command(empty_cmd(7, GET_STATUS));
    EXPECT_EQ(status_of(st).frames_ok, 6u);   // the five above and this GetStatus
    EXPECT_EQ(status_of(st).frames_bad_crc, 1u);
    EXPECT_EQ(status_of(st).frames_undecodable, 2u);
    EXPECT_EQ(status_of(st).frames_too_long, 2u);
    EXPECT_EQ(b.take(terresoro_Envelope_nack_tag).size() + b.take(terresoro_Envelope_ack_tag).size() +
                  b.take(terresoro_Envelope_status_tag).size(), 11u);  // one reply per frame
}

// "Idempotent resend": frames that are not answered commands leave the memory as it was.
TEST(Resend, GarbageBetweenACommandAndItsResendDoesNotMakeItRunTwice) {
    Board b;
    auto plan = plan_msg(5, 1, 0, {{"R", 20}});
    expect_ack(b.command(plan), 5);
    b.advance(100);
    std::vector<uint8_t> bad = encoded(plan.b);
    bad[2] ^= 0x40;
    b.send_bytes(with_delimiter(bad));                           // bad CRC
    b.send_bytes({0x05, 0x11, 0x00});                            // undecodable
    b.send(empty_cmd(0, PING));                                  // not a command
    b.send_bytes(with_delimiter(std::vector<uint8_t>(TSR_RX_BUF + 1, 0x41)));  // too long
    b.send_bytes({0x00});
    size_t from = b.msgs.size();
    expect_ack(b.command(plan), 5);                              // the resend: answered again
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED, from).empty());   // not run again
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from).empty());
}

TEST(Resend, AnOlderCommandResentAfterAnotherOneRunsAgain) {
    Board b;
    auto plan = plan_msg(5, 1, 0, {{"R", 20}});
    expect_ack(b.command(plan), 5);
    b.advance(100);
    expect_ack(b.command(empty_cmd(6, PING)), 6);
    size_t from = b.msgs.size();
    expect_ack(b.command(plan), 5);
    auto stopped = b.events(terresoro_EventKind_EVENT_STOPPED, from);
    ASSERT_EQ(stopped.size(), 1u);
    EXPECT_EQ(stopped[0].reason, terresoro_StopReason_STOP_REPLACED);
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from).size(), 1u);
}

// "seq": no order is enforced.
TEST(Seq, ASmallerSeqIsExecutedLikeAnyOther) {
    Board b;
    expect_ack(b.command(empty_cmd(10, PING)), 10);
    expect_ack(b.command(configure_msg(3, 77)), 3);
    Msg info = b.command(empty_cmd(2, HELLO));
    EXPECT_EQ(info.seq, 2u);
    EXPECT_EQ(info.env.body.info.watchdog_ms, 77u);
}

// "Event fields": STOPPED for Stop and replacement carries the clock when the command was read.
TEST(EventTime, StopAndReplacementCarryTheClockWhenTheirCommandWasRead) {
    Board b;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 20}})), 1);
    b.advance(T + 123);  // between two scheduled moments
    uint32_t t = b.now;
    expect_ack(b.command(plan_msg(2, 2, 0, {{"T1", 1}})), 2);
    auto replaced = b.events(terresoro_EventKind_EVENT_STOPPED);
    ASSERT_EQ(replaced.size(), 1u);
    EXPECT_EQ(replaced[0].time_ms, t);
    b.advance(77);
    t = b.now;
    size_t from = b.msgs.size();
    expect_ack(b.command(empty_cmd(3, STOP)), 3);
    auto stopped = b.events(terresoro_EventKind_EVENT_STOPPED, from);
    ASSERT_EQ(stopped.size(), 1u);
    EXPECT_EQ(stopped[0].reason, terresoro_StopReason_STOP_HOST);
    EXPECT_EQ(stopped[0].time_ms, t);
    EXPECT_EQ(b.limbs.back().t, t);  // the release is stamped with the same time
}

// "Watchdog": it fires at t_last + watchdog_ms + 1 however late the loop polls, and nothing
// scheduled after that moment runs.
TEST(Watchdog, FiresAtItsOwnMomentHoweverLateTheLoopPolls) {
    Board b;
    expect_ack(b.command(configure_msg(1, 1000)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"T1", 10}})), 2);
    uint32_t fed = b.now;
    b.run_until(fed + 1700, 700);  // polls at +700, +1400 (late), +1700
    auto st = b.events(terresoro_EventKind_EVENT_STOPPED);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_EQ(st[0].reason, terresoro_StopReason_STOP_WATCHDOG);
    EXPECT_EQ(st[0].time_ms, fed + 1001);
    for (const auto &e : b.events(terresoro_EventKind_EVENT_STATE_ENTERED))
        EXPECT_LE(e.time_ms, fed + 1001);
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_STATE_ENTERED).size(), 3u);  // +0, +450, +900
    EXPECT_EQ(st[0].state, 0u);  // T1's third state (0) was the one running
}

TEST(Watchdog, APlanThatEndsBeforeTheMomentIsNotStopped) {
    Board b;
    expect_ack(b.command(configure_msg(1, 3 * T + 10)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"T1", 1}})), 2);  // 3 states: done at +3T
    b.run_until(b.now + 10 * T, 5 * T);                        // one late poll past both moments
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_PLAN_DONE).size(), 1u);
}

// "Empty plans".
TEST(EmptyPlan, WhileIdleItIsDoneAtOnce) {
    Board b;
    uint32_t t = b.now;
    size_t from = b.msgs.size();
    expect_ack(b.command(plan_msg(1, 7, 0, {})), 1);
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE, from);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].plan_id, 7u);
    EXPECT_EQ(done[0].time_ms, t);
    EXPECT_EQ(done[0].step_index, 0u);
    EXPECT_EQ(done[0].cycle_index, 0u);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from).empty());
    from = b.msgs.size();
    expect_ack(b.command(states_msg(2, 8, 0, {})), 2);
    done = b.events(terresoro_EventKind_EVENT_PLAN_DONE, from);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].plan_id, 8u);
    EXPECT_EQ(done[0].cycle_index, 0u);
}

TEST(EmptyPlan, ReplacingNowStopsTheRunAndIsDoneAtOnceAppendChangesNothing) {
    Board b;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 20}})), 1);
    b.advance(T + 5);
    expect_ack(b.command(plan_msg(2, 1, 3, {})), 2);  // empty APPEND
    Msg st = b.command(empty_cmd(3, GET_STATUS));
    EXPECT_EQ(status_of(st).run, terresoro_RunState_RUN_GAITS);
    EXPECT_EQ(status_of(st).queued, 1u);
    size_t from = b.msgs.size();
    expect_ack(b.command(plan_msg(4, 9, 0, {})), 4);
    std::vector<terresoro_EventKind> kinds;
    for (size_t i = from; i < b.msgs.size(); i++)
        if (b.msgs[i].is(terresoro_Envelope_event_tag)) kinds.push_back(b.msgs[i].ev().kind);
    EXPECT_EQ(kinds, (std::vector<terresoro_EventKind>{terresoro_EventKind_EVENT_STOPPED,
                                                        terresoro_EventKind_EVENT_PLAN_DONE}));
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_PLAN_DONE, from)[0].plan_id, 9u);
    for (int i = 0; i < 4; i++) EXPECT_NE(b.drive[i], LIMB_FORWARD);
}

TEST(EmptyPlan, AfterStepEndsTheRunAtItsBoundaryThenIsDone) {
    Board b;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"T1", 1}, {"R", 5}})), 1);
    uint32_t t0 = b.now;
    b.advance(10);
    size_t from = b.msgs.size();
    expect_ack(b.command(plan_msg(2, 6, 2, {})), 2);
    b.advance(3 * T);
    auto step_done = b.events(terresoro_EventKind_EVENT_STEP_DONE, from);
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE, from);
    ASSERT_EQ(step_done.size(), 1u);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(step_done[0].plan_id, 1u);
    EXPECT_EQ(done[0].plan_id, 6u);
    EXPECT_EQ(done[0].time_ms, t0 + 3 * T);
}

// "Replace modes": a state sequence replaced AFTER_* gets no event of its own.
TEST(StateSequence, ReplacedAfterACycleEndsWithTheNewRunsFirstStateOnly) {
    Board b;
    expect_ack(b.command(states_msg(1, 3, 0, {1, 2, 3, 4, 5})), 1);
    uint32_t t0 = b.now;
    b.advance(100);
    size_t from = b.msgs.size();
    expect_ack(b.command(plan_msg(2, 4, 1, {{"T1", 1}})), 2);
    b.advance(T - 100);
    std::vector<terresoro_Event> evs;
    for (size_t i = from; i < b.msgs.size(); i++)
        if (b.msgs[i].is(terresoro_Envelope_event_tag)) evs.push_back(b.msgs[i].ev());
    ASSERT_EQ(evs.size(), 1u);
    EXPECT_EQ(evs[0].kind, terresoro_EventKind_EVENT_STATE_ENTERED);
    EXPECT_EQ(evs[0].plan_id, 4u);
    EXPECT_EQ(evs[0].state, 2u);  // T1's first state
    EXPECT_EQ(evs[0].time_ms, t0 + T);
}

// "Event fields": PLAN_DONE of a state sequence: step_index 0, cycle_index = states run.
TEST(StateSequence, PlanDoneCountsTheStatesOfEveryChunk) {
    Board b;
    std::vector<uint8_t> chunk(64);
    for (size_t i = 0; i < chunk.size(); i++) chunk[i] = (uint8_t)(i % 16);
    expect_ack(b.command(states_msg(1, 5, 0, chunk)), 1);
    expect_ack(b.command(states_msg(2, 5, 3, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10})), 2);
    b.advance(80 * T, 50);
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].step_index, 0u);
    EXPECT_EQ(done[0].cycle_index, 74u);
}

// "Status": queued reaches max_states + 1 for a full state buffer, and no more.
TEST(Status, QueuedOfAStateSequenceReachesMaxStatesPlusOne) {
    Board b;
    std::vector<uint8_t> chunk(64, 3);
    expect_ack(b.command(states_msg(1, 5, 0, chunk)), 1);
    expect_ack(b.command(states_msg(2, 5, 3, chunk)), 2);
    expect_ack(b.command(states_msg(3, 5, 3, {7})), 3);
    Msg st = b.command(empty_cmd(4, GET_STATUS));
    EXPECT_EQ(status_of(st).queued, (uint32_t)TSR_MAX_STATES + 1);
    expect_nack(b.command(states_msg(5, 5, 3, {7})), 5, terresoro_Error_ERROR_QUEUE_FULL, 0);
}

// "Errors": cycles are 16-bit in the firmware.
TEST(Cycles, MoreThan65535IsInvalidAnd65535IsAccepted) {
    Board b;
    expect_nack(b.command(plan_msg(1, 1, 0, {{"T1", 1}, {"R", 65536}})), 1,
                terresoro_Error_ERROR_INVALID_CYCLES, 1);
    expect_nack(b.command(plan_msg(2, 1, 0, {{"R", 0xFFFFFFFFu}})), 2,
                terresoro_Error_ERROR_INVALID_CYCLES, 0);
    expect_ack(b.command(plan_msg(3, 1, 0, {{"R", 65535}})), 3);
}

// "Errors": mode is any 32-bit value, the same on every board.
TEST(Mode, ALargeOrNegativeModeIsABadModeNotMalformed) {
    Board b;
    expect_nack(b.command(plan_msg(1, 1, 70000, {{"R", 1}})), 1, terresoro_Error_ERROR_BAD_MODE, 0);
    Pb p;  // mode = -1: a 10-byte varint, as protobuf writes a negative enum
    p.u32(1, 1).u32(2, 0xFFFFFFFFFFFFFFFFull).msg(3, Pb().str(1, "R").u32(2, 1));
    expect_nack(b.command(envelope(2, PLAN, p)), 2, terresoro_Error_ERROR_BAD_MODE, 0);
    Pb q;  // mode with a fixed32 wire type: malformed
    q.u32(1, 1);
    q.b.insert(q.b.end(), {0x15, 0x01, 0x00, 0x00, 0x00});
    size_t from = b.msgs.size();
    b.send(envelope(3, PLAN, q));
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
}
