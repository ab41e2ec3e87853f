// test_dedup: the duplicate-request memory on its own clock: fresh, in flight, answered, forgotten after an
// error, expired after the window, bounded by its capacity.
#include "dedup.h"

#include <gtest/gtest.h>

namespace {

using lit::server::Dedup;
using lit::server::DedupOptions;
using Seen = Dedup::Seen;
using namespace std::chrono_literals;
namespace msg = lit::msg;

// two request writers (their GUIDs differ in the participant prefix, as two processes' do)
const msg::Guid w1{1, 2, 3}, w2{4, 5, 6};

msg::Reply reply(const std::string& client, uint64_t id, msg::StatusCode status, float action = 0, const msg::Guid& writer = w1) {
    msg::Reply r;
    r.requester(writer);
    r.client_id(client);
    r.request_id(id);
    r.status(status);
    r.actions({action});
    return r;
}

TEST(Dedup, ACopyIsInFlightUntilItsReplyThenAnsweredFromIt) {
    Dedup d(DedupOptions{1000ms, 16});
    const auto t0 = Dedup::Clock::now();
    msg::Reply stored;
    EXPECT_EQ(d.admit(w1, "a", 1, &stored, t0), Seen::fresh);
    EXPECT_EQ(d.admit(w1, "a", 1, &stored, t0), Seen::in_flight);
    EXPECT_EQ(d.admit(w1, "b", 1, &stored, t0), Seen::fresh);  // another client's id 1 is another request
    EXPECT_EQ(d.admit(w1, "a", 2, &stored, t0), Seen::fresh);
    d.replied(reply("a", 1, msg::OK, 0.5f), t0 + 10ms);
    ASSERT_EQ(d.admit(w1, "a", 1, &stored, t0 + 20ms), Seen::answered);
    ASSERT_EQ(stored.actions().size(), 1u);
    EXPECT_EQ(stored.actions()[0], 0.5f);
    EXPECT_EQ(d.admit(w1, "a", 1, &stored, t0 + 1009ms), Seen::answered);  // the window runs from the reply
    EXPECT_EQ(d.admit(w1, "a", 1, &stored, t0 + 1010ms), Seen::fresh);     // forgotten: computed again
}

// two clients that share a client_id (or one restarted with its old id) have their own requests and replies
TEST(Dedup, AnotherWritersRequestWithTheSameIdsIsFresh) {
    Dedup d(DedupOptions{1000ms, 16});
    const auto t0 = Dedup::Clock::now();
    msg::Reply stored;
    EXPECT_EQ(d.admit(w1, "robot", 1, &stored, t0), Seen::fresh);
    EXPECT_EQ(d.admit(w2, "robot", 1, &stored, t0), Seen::fresh);
    d.replied(reply("robot", 1, msg::OK, 0.5f, w1), t0);
    d.replied(reply("robot", 1, msg::OK, 0.7f, w2), t0);
    ASSERT_EQ(d.admit(w2, "robot", 1, &stored, t0 + 1ms), Seen::answered);
    EXPECT_EQ(stored.actions().at(0), 0.7f);
    ASSERT_EQ(d.admit(w1, "robot", 1, &stored, t0 + 1ms), Seen::answered);
    EXPECT_EQ(stored.actions().at(0), 0.5f);
}

TEST(Dedup, AnErrorReplyIsNotRemembered) {
    Dedup d(DedupOptions{1000ms, 16});
    const auto t0 = Dedup::Clock::now();
    for (auto status : {msg::BUSY, msg::DEADLINE_EXCEEDED, msg::INVALID_ARGUMENT, msg::UNKNOWN_MODEL, msg::INTERNAL}) {
        EXPECT_EQ(d.admit(w1, "a", 7, nullptr, t0), Seen::fresh);
        d.replied(reply("a", 7, status), t0);
        EXPECT_EQ(d.admit(w1, "a", 7, nullptr, t0), Seen::fresh) << "after status " << int(status);
        d.replied(reply("a", 7, msg::BUSY), t0);  // leave it unknown for the next round
    }
    EXPECT_EQ(d.size(), 0u);
}

TEST(Dedup, CapacityForgetsTheOldestAnsweredFirst) {
    Dedup d(DedupOptions{60s, 3});
    const auto t0 = Dedup::Clock::now();
    for (uint64_t id = 1; id <= 5; ++id) {
        ASSERT_EQ(d.admit(w1, "a", id, nullptr, t0), Seen::fresh);
        d.replied(reply("a", id, msg::OK), t0 + std::chrono::milliseconds(id));
    }
    EXPECT_EQ(d.size(), 3u);
    EXPECT_EQ(d.admit(w1, "a", 1, nullptr, t0 + 10ms), Seen::fresh);  // the two oldest went
    EXPECT_EQ(d.admit(w1, "a", 2, nullptr, t0 + 10ms), Seen::fresh);
    EXPECT_EQ(d.admit(w1, "a", 5, nullptr, t0 + 10ms), Seen::answered);
    // in-flight requests are never forgotten to make room: their reply is still to come
    Dedup full(DedupOptions{60s, 1});
    EXPECT_EQ(full.admit(w1, "a", 1, nullptr, t0), Seen::fresh);
    EXPECT_EQ(full.admit(w1, "a", 2, nullptr, t0), Seen::fresh);
    EXPECT_EQ(full.admit(w1, "a", 1, nullptr, t0), Seen::in_flight);
    EXPECT_EQ(full.admit(w1, "a", 2, nullptr, t0), Seen::in_flight);
}

TEST(Dedup, AZeroWindowComputesEveryCopy) {
    Dedup d(DedupOptions{0ms, 16});
    EXPECT_EQ(d.admit(w1, "a", 1, nullptr), Seen::fresh);
    EXPECT_EQ(d.admit(w1, "a", 1, nullptr), Seen::fresh);
    d.replied(reply("a", 1, msg::OK));
    EXPECT_EQ(d.admit(w1, "a", 1, nullptr), Seen::fresh);
    EXPECT_EQ(d.size(), 0u);
}

}  // namespace
