// The gait executor on a fake clock: exact schedule, limb switching, unspool pulses,
// replacement at each boundary kind, append, stop, full queue, state sequences.
#include "../test_commands/fake_board.h"

using namespace fake;

namespace {

const uint32_t T = TSR_TRANSITION_MS;
const uint32_t U = TSR_UNSPOOL_MS;
// The reference library (gaits/reference.json), which the test build's table is generated from.
const std::vector<uint8_t> R = {15, 6, 4, 10, 13};
const std::vector<uint8_t> T1 = {2, 14, 0};
const std::vector<uint8_t> T2 = {1, 7, 0};

std::vector<terresoro_Event> entered(const Board &b, size_t from = 0) {
    return b.events(terresoro_EventKind_EVENT_STATE_ENTERED, from);
}

std::vector<uint8_t> states_of(const std::vector<terresoro_Event> &evs) {
    std::vector<uint8_t> s;
    for (const auto &e : evs) s.push_back((uint8_t)e.state);
    return s;
}

std::vector<uint8_t> repeat(std::initializer_list<std::pair<std::vector<uint8_t>, int>> parts) {
    std::vector<uint8_t> out;
    for (const auto &p : parts)
        for (int i = 0; i < p.second; i++) out.insert(out.end(), p.first.begin(), p.first.end());
    return out;
}

}  // namespace

TEST(PowerUp, AllLimbsCoastIdleAndBootSent) {
    Board b(5000);
    ASSERT_EQ(b.limbs.size(), 4u);
    for (int i = 0; i < 4; i++) {
        EXPECT_EQ(b.limbs[i].limb, i);
        EXPECT_EQ(b.limbs[i].drive, LIMB_COAST);
        EXPECT_EQ(b.limbs[i].t, 5000u);
    }
    ASSERT_EQ(b.msgs.size(), 1u);
    ASSERT_TRUE(b.msgs[0].is(terresoro_Envelope_event_tag));
    EXPECT_EQ(b.msgs[0].seq, 0u);
    EXPECT_EQ(b.msgs[0].ev().kind, terresoro_EventKind_EVENT_BOOT);
    EXPECT_EQ(b.msgs[0].ev().time_ms, 5000u);
    Msg st = b.command(empty_cmd(1, GET_STATUS));
    ASSERT_TRUE(st.is(terresoro_Envelope_status_tag));
    EXPECT_EQ(st.env.body.status.run, terresoro_RunState_RUN_IDLE);
    EXPECT_EQ(st.env.body.status.queued, 0u);
    // Nothing moves by itself.
    b.limbs.clear();
    b.advance(10 * T, 7);
    EXPECT_TRUE(b.limbs.empty());
}

TEST(Schedule, EachStateStartsAtExactlyKTimesTransition) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 7, 0, {{"T1", 3}, {"R", 2}})), 1);
    // A loop that polls at awkward intervals must not shift the schedule.
    b.advance(20 * T, 13);
    auto ev = entered(b);
    auto want = repeat({{T1, 3}, {R, 2}});
    ASSERT_EQ(states_of(ev), want);
    for (size_t k = 0; k < ev.size(); k++) EXPECT_EQ(ev[k].time_ms, t0 + k * T) << "state " << k;
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].time_ms, t0 + want.size() * T);
    EXPECT_EQ(done[0].plan_id, 7u);
}

TEST(Schedule, NoDriftWhenTheLoopIsLate) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 3, 0, {{"R", 4}})), 1);
    b.advance(21 * T, 1000);  // polled only once a second: several deadlines per poll
    auto ev = entered(b);
    ASSERT_EQ(ev.size(), 20u);
    for (size_t k = 0; k < ev.size(); k++) EXPECT_EQ(ev[k].time_ms, t0 + k * T);
    // Limb changes carry the scheduled time too.
    for (const auto &c : b.limbs)
        if (c.t >= t0 && c.drive != LIMB_COAST) {
            EXPECT_EQ((c.t - t0) % T, 0u);
        }
}

TEST(Schedule, CycleStepAndPlanEventsCarryIndexes) {
    Board b;
    expect_ack(b.command(plan_msg(1, 42, 0, {{"T1", 2}, {"T2", 1}})), 1);
    b.advance(10 * T);
    auto cyc = b.events(terresoro_EventKind_EVENT_CYCLE_DONE);
    ASSERT_EQ(cyc.size(), 3u);
    EXPECT_EQ(cyc[0].step_index, 0u); EXPECT_EQ(cyc[0].cycle_index, 0u);
    EXPECT_EQ(cyc[1].step_index, 0u); EXPECT_EQ(cyc[1].cycle_index, 1u);
    EXPECT_EQ(cyc[2].step_index, 1u); EXPECT_EQ(cyc[2].cycle_index, 0u);
    auto steps = b.events(terresoro_EventKind_EVENT_STEP_DONE);
    ASSERT_EQ(steps.size(), 2u);
    EXPECT_EQ(steps[0].step_index, 0u);
    EXPECT_EQ(steps[1].step_index, 1u);
    for (const auto &e : entered(b)) EXPECT_EQ(e.plan_id, 42u);
    auto ev = entered(b);
    EXPECT_EQ(ev[4].step_index, 0u);  // T1 cycle 1, second state
    EXPECT_EQ(ev[4].cycle_index, 1u);
    EXPECT_EQ(ev[6].step_index, 1u);
}

TEST(Limbs, OnlyChangedLimbsSwitchAndUnspoolLasts50ms) {
    Board b;
    b.limbs.clear();
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 2}, {"T1", 2}})), 1);
    b.advance(20 * T);
    auto want = repeat({{R, 2}, {T1, 2}});
    // Replay the state sequence (starting from all released) and compare with the outputs.
    uint8_t prev = 0;
    size_t next = 0;
    for (size_t k = 0; k <= want.size(); k++) {
        uint8_t s = k < want.size() ? want[k] : 0;  // the plan ends released
        uint32_t t = t0 + k * T;
        for (int limb = 0; limb < 4; limb++) {
            uint8_t bit = 0x8 >> limb;
            if (!((s ^ prev) & bit)) continue;
            ASSERT_LT(next, b.limbs.size());
            // changes at one time come in limb order; coasts of earlier pulses come first
            while (b.limbs[next].drive == LIMB_COAST && b.limbs[next].t < t) next++;
            ASSERT_LT(next, b.limbs.size());
            EXPECT_EQ(b.limbs[next].limb, limb) << "state " << k;
            EXPECT_EQ(b.limbs[next].t, t) << "state " << k;
            EXPECT_EQ(b.limbs[next].drive, (s & bit) ? LIMB_FORWARD : LIMB_REVERSE) << "state " << k;
            next++;
        }
        prev = s;
    }
    // Every reverse pulse ends in a coast exactly U later, unless the limb curls again first.
    int pulses = 0;
    for (size_t i = 0; i < b.limbs.size(); i++) {
        if (b.limbs[i].drive != LIMB_REVERSE) continue;
        pulses++;
        for (size_t j = i + 1; j < b.limbs.size(); j++) {
            if (b.limbs[j].limb != b.limbs[i].limb) continue;
            EXPECT_EQ(b.limbs[j].drive, LIMB_COAST);
            EXPECT_EQ(b.limbs[j].t, b.limbs[i].t + U);
            break;
        }
    }
    EXPECT_GT(pulses, 5);
    // The number of changes is exactly the number of bit flips plus one coast per pulse.
    int flips = 0;
    prev = 0;
    for (size_t k = 0; k <= want.size(); k++) {
        uint8_t s = k < want.size() ? want[k] : 0;
        flips += __builtin_popcount((s ^ prev) & 0xF);
        prev = s;
    }
    EXPECT_EQ((int)b.limbs.size(), flips + pulses);
    for (int i = 0; i < 4; i++) EXPECT_EQ(b.drive[i], LIMB_COAST);
}

TEST(Replace, NowStopsTheOldPlanAndStartsAtOnce) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 5}})), 1);
    b.advance(2 * T + 100);  // in the third state of R
    uint32_t t1 = b.now;
    size_t from = b.msgs.size();
    expect_ack(b.command(plan_msg(2, 2, terresoro_Replace_REPLACE_NOW, {{"T1", 1}})), 2);
    // Ack first, then STOPPED(REPLACED) for plan 1, then plan 2's first state.
    ASSERT_GE(b.msgs.size(), from + 3);
    EXPECT_TRUE(b.msgs[from].is(terresoro_Envelope_ack_tag));
    EXPECT_EQ(b.msgs[from + 1].ev().kind, terresoro_EventKind_EVENT_STOPPED);
    EXPECT_EQ(b.msgs[from + 1].ev().reason, terresoro_StopReason_STOP_REPLACED);
    EXPECT_EQ(b.msgs[from + 1].ev().plan_id, 1u);
    EXPECT_EQ(b.msgs[from + 2].ev().kind, terresoro_EventKind_EVENT_STATE_ENTERED);
    EXPECT_EQ(b.msgs[from + 2].ev().plan_id, 2u);
    EXPECT_EQ(b.msgs[from + 2].ev().time_ms, t1);
    b.advance(5 * T);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), (std::vector<uint8_t>{15, 6, 4, 2, 14, 0}));
    EXPECT_EQ(ev[2].time_ms, t0 + 2 * T);
    for (int k = 0; k < 3; k++) EXPECT_EQ(ev[3 + k].time_ms, t1 + k * T);
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].plan_id, 2u);
}

TEST(Replace, AfterCycleWaitsForTheEndOfTheCurrentCycle) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 5}, {"T2", 3}})), 1);
    b.advance(5 * T + 2 * T + 10);  // cycle 1 of R, third state
    expect_ack(b.command(plan_msg(2, 2, terresoro_Replace_REPLACE_AFTER_CYCLE, {{"T1", 1}})), 2);
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_STOPPED).empty());
    b.advance(10 * T);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), repeat({{R, 2}, {T1, 1}}));
    EXPECT_EQ(ev[10].time_ms, t0 + 10 * T);  // the boundary, on schedule
    EXPECT_EQ(ev[10].plan_id, 2u);
    EXPECT_EQ(ev[10].step_index, 0u);
    EXPECT_EQ(ev[10].cycle_index, 0u);
    EXPECT_EQ(ev[9].plan_id, 1u);
    auto steps = b.events(terresoro_EventKind_EVENT_STEP_DONE);
    ASSERT_EQ(steps.size(), 2u);  // R (cut short after cycle 1), then T1
    EXPECT_EQ(steps[0].plan_id, 1u);
    EXPECT_EQ(steps[0].cycle_index, 1u);
    EXPECT_EQ(steps[1].plan_id, 2u);
}

TEST(Replace, AfterStepFinishesAllCyclesOfTheCurrentStep) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"T1", 3}, {"T2", 3}})), 1);
    b.advance(T + 5);  // cycle 0 of T1
    expect_ack(b.command(plan_msg(2, 9, terresoro_Replace_REPLACE_AFTER_STEP, {{"R", 1}})), 2);
    b.advance(20 * T);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), repeat({{T1, 3}, {R, 1}}));
    EXPECT_EQ(ev[9].time_ms, t0 + 9 * T);
    EXPECT_EQ(ev[9].plan_id, 9u);
    EXPECT_EQ(ev[8].plan_id, 1u);
}

TEST(Replace, AfterBoundaryFromIdleStartsNow) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 4, terresoro_Replace_REPLACE_AFTER_STEP, {{"T1", 1}})), 1);
    auto ev = entered(b);
    ASSERT_EQ(ev.size(), 1u);
    EXPECT_EQ(ev[0].time_ms, t0);
}

TEST(Append, StepsContinueTheRunningPlan) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 5, 0, {{"T1", 1}})), 1);
    b.advance(T);
    expect_ack(b.command(plan_msg(2, 5, terresoro_Replace_APPEND, {{"R", 1}, {"T2", 2}})), 2);
    b.advance(20 * T);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), repeat({{T1, 1}, {R, 1}, {T2, 2}}));
    for (size_t k = 0; k < ev.size(); k++) EXPECT_EQ(ev[k].time_ms, t0 + k * T);
    EXPECT_EQ(ev.back().step_index, 2u);  // appended steps keep counting
    EXPECT_EQ(ev.back().plan_id, 5u);
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_PLAN_DONE).size(), 1u);
}

TEST(Stop, ReleasesAllLimbsAtOnceAndDropsThePlan) {
    Board b;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"R", 5}})), 1);
    b.advance(T + U + 10);  // state 6 = limbs 1 and 2 curled, the unspool of 0 and 3 over
    b.limbs.clear();
    uint32_t ts = b.now;
    size_t from = b.msgs.size();
    expect_ack(b.command(empty_cmd(2, STOP)), 2);
    auto stopped = b.events(terresoro_EventKind_EVENT_STOPPED, from);
    ASSERT_EQ(stopped.size(), 1u);
    EXPECT_EQ(stopped[0].reason, terresoro_StopReason_STOP_HOST);
    EXPECT_EQ(stopped[0].time_ms, ts);
    ASSERT_EQ(b.limbs.size(), 2u);
    for (const auto &c : b.limbs) {
        EXPECT_EQ(c.drive, LIMB_REVERSE);
        EXPECT_EQ(c.t, ts);
    }
    EXPECT_EQ(b.limbs[0].limb, 1);
    EXPECT_EQ(b.limbs[1].limb, 2);
    b.advance(10 * T);
    ASSERT_EQ(b.limbs.size(), 4u);
    EXPECT_EQ(b.limbs[2].drive, LIMB_COAST);
    EXPECT_EQ(b.limbs[2].t, ts + U);
    EXPECT_EQ(b.limbs[3].drive, LIMB_COAST);
    EXPECT_EQ(entered(b, from).size(), 0u);  // nothing more runs
    EXPECT_TRUE(b.events(terresoro_EventKind_EVENT_PLAN_DONE).empty());
    Msg st = b.command(empty_cmd(3, GET_STATUS));
    EXPECT_EQ(st.env.body.status.run, terresoro_RunState_RUN_IDLE);
    // APPEND after a stop has nothing to extend.
    expect_nack(b.command(plan_msg(4, 1, terresoro_Replace_APPEND, {{"R", 1}})), 4,
                terresoro_Error_ERROR_BAD_MODE, 0);
}

TEST(Queue, FullQueueIsRejectedAndTheRunningPlanUntouched) {
    // Reference run: 32 steps, nothing else sent.
    Steps full;
    for (int i = 0; i < TSR_MAX_STEPS; i++) full.push_back({i % 2 ? "T1" : "T2", 1});
    Board ref;
    expect_ack(ref.command(plan_msg(1, 3, 0, full)), 1);
    ref.advance(100 * T);

    Board b;
    expect_ack(b.command(plan_msg(1, 3, 0, full)), 1);
    b.advance(T / 2);
    expect_nack(b.command(plan_msg(2, 3, terresoro_Replace_APPEND, {{"R", 1}})), 2,
                terresoro_Error_ERROR_QUEUE_FULL, 0);
    Msg st = b.command(empty_cmd(3, GET_STATUS));
    EXPECT_EQ(st.env.body.status.queued, (uint32_t)TSR_MAX_STEPS);
    b.advance(100 * T - T / 2);
    auto a = entered(ref), c = entered(b);
    ASSERT_EQ(a.size(), c.size());
    for (size_t k = 0; k < a.size(); k++) {
        EXPECT_EQ(a[k].state, c[k].state);
        EXPECT_EQ(a[k].time_ms, c[k].time_ms);
    }
    EXPECT_EQ(a.size(), 32u * 3u);
}

TEST(Queue, AppendThatOverflowsReportsFreeSlots) {
    Board b;
    Steps s30(30, {"T1", 2});
    expect_ack(b.command(plan_msg(1, 3, 0, s30)), 1);
    expect_nack(b.command(plan_msg(2, 3, terresoro_Replace_APPEND, Steps(3, {"R", 1}))), 2,
                terresoro_Error_ERROR_QUEUE_FULL, 2);
    expect_ack(b.command(plan_msg(3, 3, terresoro_Replace_APPEND, Steps(2, {"R", 1}))), 3);
    Msg st = b.command(empty_cmd(4, GET_STATUS));
    EXPECT_EQ(st.env.body.status.queued, 32u);
}

TEST(Queue, OversizedPlanIsRejectedAndTheRunningPlanUntouched) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"T1", 4}})), 1);
    b.advance(T + 1);
    Steps big(TSR_MAX_STEPS + 1, {"R", 1});
    expect_nack(b.command(plan_msg(2, 2, 0, big)), 2, terresoro_Error_ERROR_PLAN_TOO_LONG,
                TSR_MAX_STEPS);
    // After the current step, one slot is the running step's.
    Steps just(TSR_MAX_STEPS, {"R", 1});
    expect_nack(b.command(plan_msg(3, 2, terresoro_Replace_REPLACE_AFTER_STEP, just)), 3,
                terresoro_Error_ERROR_PLAN_TOO_LONG, TSR_MAX_STEPS - 1);
    b.advance(20 * T);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), repeat({{T1, 4}}));
    for (size_t k = 0; k < ev.size(); k++) {
        EXPECT_EQ(ev[k].time_ms, t0 + k * T);
        EXPECT_EQ(ev[k].plan_id, 1u);
    }
}

TEST(StateSequence, EulerTourStreamedInChunksRunsOnSchedule) {
    // 241 states, as an Euler tour of the 16-state transition graph has; sent as the host does:
    // the first chunk replaces, the rest are appended as room frees up.
    std::vector<uint8_t> tour;
    for (int i = 0; i < 241; i++) tour.push_back((uint8_t)((i * 7 + i / 16) % 16));
    Board b;
    uint32_t t0 = b.now;
    size_t sent = 0;
    uint32_t seq = 1;
    while (sent < tour.size()) {
        Msg st = b.command(empty_cmd(seq++, GET_STATUS));
        uint32_t queued = st.env.body.status.queued;
        uint32_t room = sent == 0 ? TSR_CHUNK_STATES : TSR_MAX_STATES - (queued ? queued - 1 : 0);
        if (room >= TSR_CHUNK_STATES || sent + room >= tour.size()) {
            size_t n = std::min<size_t>(std::min<size_t>(room, TSR_CHUNK_STATES), tour.size() - sent);
            std::vector<uint8_t> chunk(tour.begin() + sent, tour.begin() + sent + n);
            uint32_t mode = sent == 0 ? terresoro_Replace_REPLACE_NOW : terresoro_Replace_APPEND;
            expect_ack(b.command(states_msg(seq, 77, mode, chunk)), seq);
            seq++;
            sent += n;
        }
        b.advance(T * 20);
    }
    b.advance(T * 300);
    auto ev = entered(b);
    ASSERT_EQ(states_of(ev), tour);
    for (size_t k = 0; k < ev.size(); k++) {
        EXPECT_EQ(ev[k].time_ms, t0 + k * T);
        EXPECT_EQ(ev[k].cycle_index, k);  // for a state sequence: index of the state
        EXPECT_EQ(ev[k].plan_id, 77u);
    }
    auto done = b.events(terresoro_EventKind_EVENT_PLAN_DONE);
    ASSERT_EQ(done.size(), 1u);
    EXPECT_EQ(done[0].time_ms, t0 + 241 * T);
}

TEST(StateSequence, ReplacesAGaitPlanAfterTheCycleAndBack) {
    Board b;
    uint32_t t0 = b.now;
    expect_ack(b.command(plan_msg(1, 1, 0, {{"T1", 3}})), 1);
    b.advance(10);
    expect_ack(b.command(states_msg(2, 2, terresoro_Replace_REPLACE_AFTER_CYCLE, {5, 9})), 2);
    b.advance(3 * T);  // T1's cycle is over: in state 5 of the sequence
    // A gait plan after the state sequence's current state.
    expect_ack(b.command(plan_msg(3, 3, terresoro_Replace_REPLACE_AFTER_CYCLE, {{"T2", 1}})), 3);
    b.advance(20 * T);
    auto ev = entered(b);
    // T1 cycle 0, then state 5 (the sequence's current state when plan 3 came), then T2.
    ASSERT_EQ(states_of(ev), (std::vector<uint8_t>{2, 14, 0, 5, 1, 7, 0}));
    for (size_t k = 0; k < ev.size(); k++) EXPECT_EQ(ev[k].time_ms, t0 + k * T);
    EXPECT_EQ(ev[3].plan_id, 2u);
    EXPECT_EQ(ev[4].plan_id, 3u);
}

// No silent failure: a push beyond the queue's capacity is refused (the firmware then stops
// rather than run half a command), and what was queued is untouched.
TEST(Queue, PushBeyondCapacityIsRefusedNotDropped) {
    Board b;
    exec_t &e = b.fw.exec;
    exec_begin(&e, 0, 1, MODE_REPLACE_NOW, b.now);
    for (int i = 0; i < TSR_MAX_STEPS; i++) ASSERT_TRUE(exec_push_step(&e, 0, 1));
    EXPECT_FALSE(exec_push_step(&e, 0, 1));
    EXPECT_EQ(e.step_count, TSR_MAX_STEPS);
    exec_stop(&e, STOPR_HOST, b.now);
    exec_begin(&e, 1, 2, MODE_REPLACE_NOW, b.now);
    for (int i = 0; i < TSR_MAX_STATES; i++) ASSERT_TRUE(exec_push_state(&e, (uint8_t)(i % 16)));
    EXPECT_FALSE(exec_push_state(&e, 1));
    EXPECT_EQ(e.st_count, TSR_MAX_STATES);
    static_assert(sizeof e.states == (TSR_MAX_STATES + 1) / 2, "two states per byte");
}

// fw_next_deadline (what the native program's lockstep mode tells the host, so the host may let
// time pass without moving the board): after every millisecond's poll it is the time of the next
// thing the firmware does by itself, a limb output changing or an event written. The judge is
// the board's own record of both over the whole run, polled every millisecond. Covers state
// ends, unspool pulses, a plan's end and, with the watchdog on, its firing; and "nothing" once
// everything is over.
namespace {

void expect_deadlines_are_the_next_outputs(Board &b, uint32_t span) {
    std::vector<std::pair<uint32_t, int64_t>> told;   // (now, deadline told, -1: none)
    size_t limb0 = b.limbs.size(), msg0 = b.msgs.size();
    for (uint32_t k = 0; k < span; k++) {
        uint32_t t = 0;
        told.push_back({b.now, fw_next_deadline(&b.fw, &t) ? (int64_t)t : -1});
        b.advance(1);
    }
    std::vector<uint32_t> outputs;
    for (size_t i = limb0; i < b.limbs.size(); i++) outputs.push_back(b.limbs[i].t);
    for (size_t i = msg0; i < b.msgs.size(); i++)
        if (b.msgs[i].is(terresoro_Envelope_event_tag)) outputs.push_back(b.msgs[i].ev().time_ms);
    ASSERT_GT(outputs.size(), 10u);
    for (const auto &nd : told) {
        int64_t first = -1;
        for (uint32_t o : outputs)
            if (o > nd.first && (first < 0 || o < first)) first = o;
        ASSERT_EQ(nd.second, first) << "at t=" << nd.first;
    }
    EXPECT_EQ(told.back().second, -1);      // all over: nothing scheduled
}

}  // namespace

TEST(NextDeadline, IsTheNextOutputThroughAPlanToItsEnd) {
    Board b;
    expect_ack(b.command(configure_msg(1, 0)), 1);           // watchdog off
    expect_ack(b.command(plan_msg(2, 3, 0, {{"R", 2}, {"T1", 3}})), 2);
    expect_deadlines_are_the_next_outputs(b, 22 * T);
    EXPECT_EQ(b.events(terresoro_EventKind_EVENT_PLAN_DONE).size(), 1u);
}

TEST(NextDeadline, IsTheWatchdogWhenItFiresFirst) {
    Board b;
    expect_ack(b.command(configure_msg(1, 1000)), 1);
    expect_ack(b.command(plan_msg(2, 3, 0, {{"R", 100}})), 2);
    expect_deadlines_are_the_next_outputs(b, 1000 + 4 * T);
    auto st = b.events(terresoro_EventKind_EVENT_STOPPED);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_EQ(st[0].reason, terresoro_StopReason_STOP_WATCHDOG);
}
