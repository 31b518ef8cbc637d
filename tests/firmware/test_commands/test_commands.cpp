// Commands and replies: Info, Status, every Nack path, idempotent resend, the watchdog.
#include "fake_board.h"

using namespace fake;

namespace {
const uint32_t T = TSR_TRANSITION_MS;

std::vector<uint8_t> bad_crc_frame() {
    auto msg = empty_cmd(1, HELLO).b;
    uint16_t crc = crc16_ccitt_false(msg.data(), msg.size()) ^ 0x0100;
    msg.push_back(crc & 0xFF);
    msg.push_back(crc >> 8);
    std::vector<uint8_t> out(msg.size() + 4);
    out.resize(cobs_encode(msg.data(), msg.size(), out.data(), out.size()));
    out.push_back(0);
    return out;
}

// A board running plan 1 (R x 20), so every rejection can be checked against it.
struct Running : Board {
    Running() {
        expect_ack(command(plan_msg(100, 1, 0, {{"R", 20}})), 100);
        advance(T + 3);
    }
    void expect_untouched() {
        Msg st = command(empty_cmd(9999, GET_STATUS));
        EXPECT_EQ(st.env.body.status.run, terresoro_RunState_RUN_GAITS);
        EXPECT_EQ(st.env.body.status.plan_id, 1u);
        EXPECT_TRUE(events(terresoro_EventKind_EVENT_STOPPED).empty());
        size_t from = msgs.size();
        advance(T);
        auto ev = events(terresoro_EventKind_EVENT_STATE_ENTERED, from);
        ASSERT_EQ(ev.size(), 1u);
        EXPECT_EQ(ev[0].plan_id, 1u);
    }
};
}  // namespace

TEST(Hello, InfoDescribesFirmwareAndLibrary) {
    Board b;
    Msg r = b.command(empty_cmd(1, HELLO));
    ASSERT_TRUE(r.is(terresoro_Envelope_info_tag));
    EXPECT_EQ(r.seq, 1u);
    const terresoro_Info &i = r.env.body.info;
    EXPECT_EQ(i.library_hash, 0x2f64f5e6u);  // gaits/reference.json
    EXPECT_EQ(r.gait_names, (std::vector<std::string>{"R", "T1", "T2", "T3", "T4"}));
    EXPECT_EQ(i.transition_ms, 450u);
    EXPECT_EQ(i.max_steps, (uint32_t)TSR_MAX_STEPS);
    EXPECT_EQ(i.max_states, (uint32_t)TSR_MAX_STATES);
    EXPECT_EQ(i.max_frame, (uint32_t)FW_MAX_PAYLOAD);
    EXPECT_EQ(i.watchdog_ms, (uint32_t)TSR_WATCHDOG_MS);
    EXPECT_EQ(i.clock_speed, 1u);
    EXPECT_STRNE(i.firmware_version, "");
    EXPECT_STREQ(i.board, TSR_BOARD_NAME);
}

TEST(Status, ReportsRunAndCounters) {
    Board b;
    expect_ack(b.command(plan_msg(1, 5, 0, {{"T1", 2}, {"R", 1}})), 1);
    b.advance(4 * T + 10);  // T1 cycle 1, state 14
    b.send_bytes(bad_crc_frame());
    Msg r = b.command(empty_cmd(2, GET_STATUS));
    ASSERT_TRUE(r.is(terresoro_Envelope_status_tag));
    const terresoro_Status &s = r.env.body.status;
    EXPECT_EQ(s.time_ms, b.now);
    EXPECT_EQ(s.run, terresoro_RunState_RUN_GAITS);
    EXPECT_EQ(s.plan_id, 5u);
    EXPECT_EQ(s.step_index, 0u);
    EXPECT_EQ(s.cycle_index, 1u);
    EXPECT_EQ(s.state, 14u);
    EXPECT_EQ(s.queued, 2u);
    EXPECT_EQ(s.frames_ok, 2u);
    EXPECT_EQ(s.frames_bad_crc, 1u);
}

TEST(Nack, BadCrcWithSeqZero) {
    Running b;
    size_t from = b.msgs.size();
    b.send_bytes(bad_crc_frame());
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_BAD_CRC, 0);
    b.expect_untouched();
}

TEST(Nack, UndecodableCobsAndProtobufWithSeqZero) {
    Running b;
    size_t from = b.msgs.size();
    b.send_bytes({0x05, 0x11, 0x22, 0x00});  // COBS code runs past the end of the frame
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    from = b.msgs.size();
    b.send_bytes(frame_of({0x08, 0x01, 0x5a, 0x7f, 0x01}));  // submessage longer than the frame
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    from = b.msgs.size();
    b.send_bytes(frame_of({0x08, 0x03, 0x5a, 0x04, 0x1a, 0x02, 0x0a, 0x05}));  // a Step cut short
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    from = b.msgs.size();
    // An unknown gait first, then a malformed step: malformed wins (nothing can be trusted).
    Pb plan;
    plan.msg(3, Pb().str(1, "XX").u32(2, 1));
    plan.b.insert(plan.b.end(), {0x1a, 0x02, 0x0a, 0x05});
    b.send(envelope(7, 11, plan));
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    // A known field with the wrong wire type (plan_id as a length-delimited field).
    from = b.msgs.size();
    b.send(envelope(8, 11, Pb().str(1, "x")));
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_UNDECODABLE, 0);
    Msg st = b.command(empty_cmd(5, GET_STATUS));
    EXPECT_EQ(st.env.body.status.frames_undecodable, 5u);
    b.expect_untouched();
}

TEST(Nack, UnknownGaitNamesTheStep) {
    Running b;
    expect_nack(b.command(plan_msg(1, 2, 0, {{"T1", 1}, {"T9", 1}})), 1,
                terresoro_Error_ERROR_UNKNOWN_GAIT, 1);
    expect_nack(b.command(plan_msg(2, 2, 0, {{"R", 1}, {"T1", 1}, {"TOOLONGNAME", 1}})), 2,
                terresoro_Error_ERROR_UNKNOWN_GAIT, 2);
    b.expect_untouched();
}

TEST(Nack, PlanTooLongReportsCapacity) {
    Running b;
    expect_nack(b.command(plan_msg(1, 2, 0, Steps(TSR_MAX_STEPS + 5, {"R", 1}))), 1,
                terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_MAX_STEPS);
    std::vector<uint8_t> chunk(TSR_CHUNK_STATES + 1, 3);
    expect_nack(b.command(states_msg(2, 2, 0, chunk)), 2, terresoro_Error_ERROR_PLAN_TOO_LONG,
                TSR_CHUNK_STATES);
    b.expect_untouched();
}

TEST(Nack, InvalidStateNamesTheIndex) {
    Running b;
    expect_nack(b.command(states_msg(1, 2, 0, {1, 2, 16, 3})), 1, terresoro_Error_ERROR_INVALID_STATE, 2);
    expect_nack(b.command(states_msg(2, 2, 0, {255})), 2, terresoro_Error_ERROR_INVALID_STATE, 0);
    b.expect_untouched();
}

TEST(Nack, InvalidCyclesNamesTheStep) {
    Running b;
    expect_nack(b.command(plan_msg(1, 2, 0, {{"R", 0}})), 1, terresoro_Error_ERROR_INVALID_CYCLES, 0);
    expect_nack(b.command(plan_msg(2, 2, 0, {{"R", 1}, {"T1", 70000}})), 2,
                terresoro_Error_ERROR_INVALID_CYCLES, 1);
    b.expect_untouched();
}

TEST(Nack, QueueFullReportsFreeSlots) {
    Running b;  // 1 step queued
    expect_nack(b.command(plan_msg(1, 1, terresoro_Replace_APPEND, Steps(TSR_MAX_STEPS, {"T1", 1}))), 1,
                terresoro_Error_ERROR_QUEUE_FULL, TSR_MAX_STEPS - 1);
    b.expect_untouched();
    Msg st = b.command(empty_cmd(2, GET_STATUS));
    EXPECT_EQ(st.env.body.status.queued, 1u);
}

TEST(Nack, FrameTooLongWithSeqZero) {
    Running b;
    size_t from = b.msgs.size();
    std::vector<uint8_t> big(TSR_RX_BUF * 3, 0x55);
    big.push_back(0);
    b.send_bytes(big);
    expect_nack(b.reply_since(from), 0, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    b.expect_untouched();
}

TEST(Nack, NotACommand) {
    Running b;
    expect_nack(b.command(empty_cmd(0, HELLO)), 0, terresoro_Error_ERROR_NOT_A_COMMAND, 0);  // seq 0
    expect_nack(b.command(empty_cmd(5, ACK)), 5, terresoro_Error_ERROR_NOT_A_COMMAND, 0);   // a reply
    expect_nack(b.command(Pb().u32(1, 6)), 6, terresoro_Error_ERROR_NOT_A_COMMAND, 0);      // no body
    b.expect_untouched();
}

TEST(Nack, BadMode) {
    Board idle;
    expect_nack(idle.command(plan_msg(1, 1, terresoro_Replace_APPEND, {{"R", 1}})), 1,
                terresoro_Error_ERROR_BAD_MODE, 0);
    Running b;
    expect_nack(b.command(plan_msg(1, 2, terresoro_Replace_APPEND, {{"R", 1}})), 1,
                terresoro_Error_ERROR_BAD_MODE, 0);  // another plan's id
    expect_nack(b.command(states_msg(2, 1, terresoro_Replace_APPEND, {1, 2})), 2,
                terresoro_Error_ERROR_BAD_MODE, 0);  // states onto a gait plan
    expect_nack(b.command(plan_msg(3, 2, 9, {{"R", 1}})), 3, terresoro_Error_ERROR_BAD_MODE, 0);
    b.expect_untouched();
}

TEST(Resend, SameSeqIsAnsweredAgainNotExecutedAgain) {
    Board b;
    uint32_t t0 = b.now;
    auto plan = frame_of(plan_msg(5, 1, 0, {{"R", 2}}).b);
    b.send_bytes(plan);
    expect_ack(b.reply_since(1), 5);
    b.advance(T + 7);
    size_t from = b.msgs.size();
    b.send_bytes(plan);  // the host lost the Ack and sends again
    expect_ack(b.reply_since(from), 5);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());
    b.advance(12 * T);
    auto ev = b.events(terresoro_EventKind_EVENT_STATE_ENTERED);
    ASSERT_EQ(ev.size(), 10u);
    for (size_t k = 0; k < ev.size(); k++) EXPECT_EQ(ev[k].time_ms, t0 + k * T);
    // A resent rejected command gets the same Nack; a new seq is executed.
    auto bad = frame_of(plan_msg(6, 1, 0, {{"XX", 1}}).b);
    b.send_bytes(bad);
    from = b.msgs.size();
    b.send_bytes(bad);
    expect_nack(b.reply_since(from), 6, terresoro_Error_ERROR_UNKNOWN_GAIT, 0);
    expect_ack(b.command(plan_msg(7, 1, 0, {{"R", 1}})), 7);
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_STATE_ENTERED).size(), 11u);
}

TEST(Resend, SameSeqWithOtherBytesIsANewCommand) {
    // A host that restarted its seq count must not get the old command's reply.
    Board b;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 2}})), 1);
    Msg r = b.command(empty_cmd(1, HELLO));
    EXPECT_TRUE(r.is(terresoro_Envelope_info_tag));
    EXPECT_EQ(r.seq, 1u);
    // ...and that one is now the command a resend repeats.
    Msg again = b.command(empty_cmd(1, HELLO));
    EXPECT_TRUE(again.is(terresoro_Envelope_info_tag));
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_STOPPED).size(), 0u);
}

TEST(Commands, PingAndConfigure) {
    Board b;
    expect_ack(b.command(empty_cmd(1, PING)), 1);
    expect_ack(b.command(configure_msg(2, 1234)), 2);
    Msg r = b.command(empty_cmd(3, HELLO));
    EXPECT_EQ(r.env.body.info.watchdog_ms, 1234u);
}

TEST(Watchdog, SilentHostStopsTheRunningPlan) {
    Board b;
    expect_ack(b.command(configure_msg(1, 1000)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"R", 100}})), 2);
    uint32_t fed = b.now;
    b.advance(1000);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());  // exactly watchdog_ms: fine
    b.advance(1);
    auto st = b.events(terresoro_EventKind_EVENT_STOPPED);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_EQ(st[0].reason, terresoro_StopReason_STOP_WATCHDOG);
    EXPECT_EQ(st[0].time_ms, fed + 1001);
    EXPECT_EQ(st[0].plan_id, 3u);
    for (int i = 0; i < 4; i++) EXPECT_NE(b.drive[i], LIMB_FORWARD);  // released
    b.advance(100);
    for (int i = 0; i < 4; i++) EXPECT_EQ(b.drive[i], LIMB_COAST);
    size_t from = b.msgs.size();
    b.advance(5 * T);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from).empty());
}

TEST(Watchdog, AnyValidFrameFeedsIt) {
    Board b;
    expect_ack(b.command(configure_msg(1, 1000)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"R", 100}})), 2);
    for (uint32_t seq = 3; seq < 23; seq++) {
        b.advance(900);
        // a Nack'ed but valid frame counts as the host being alive
        if (seq % 2) b.command(empty_cmd(seq, PING));
        else b.command(plan_msg(seq, 3, 9, {{"R", 1}}));
    }
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());
    // Frames with a bad CRC do not.
    for (int i = 0; i < 3; i++) {
        b.advance(400);
        b.send_bytes(bad_crc_frame());
    }
    auto st = b.events(terresoro_EventKind_EVENT_STOPPED);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_EQ(st[0].reason, terresoro_StopReason_STOP_WATCHDOG);
}

TEST(Watchdog, OffByZeroAndSetFromTheCommandLine) {
    Board b;
    expect_ack(b.command(configure_msg(1, 0)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"T1", 10}})), 2);
    b.advance(40 * T, 50);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_PLAN_DONE).size(), 1u);

    Board c;
    fw_set_watchdog(&c.fw, 500);  // what --watchdog-ms does
    Msg r = c.command(empty_cmd(1, HELLO));
    EXPECT_EQ(r.env.body.info.watchdog_ms, 500u);
    c.advance(5000);  // idle: nothing to stop, and a long silence before a plan is fine
    expect_ack(c.command(plan_msg(2, 3, 0, {{"T1", 10}})), 2);
    c.advance(500);
    EXPECT_TRUE(c.events(terresoro_EventKind_EVENT_STOPPED).empty());
    c.advance(10);
    EXPECT_EQ(c.events(terresoro_EventKind_EVENT_STOPPED).size(), 1u);
}
