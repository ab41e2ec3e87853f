// test_broker: the action broker's replan threshold, skipping of executed ticks and chunk blending,
// with a chunk source the test controls (no DDS, no model).
#include "lit/broker.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <deque>
#include <future>
#include <mutex>

namespace {

using namespace std::chrono_literals;

// chunk of horizon 4, action dim 2: action i of chunk base is {base + i, base + i}.
lit::InferResult chunk(float base) {
    lit::InferResult r;
    r.reply.status(lit::msg::OK);
    r.reply.horizon(4), r.reply.action_dim(2);
    for (int i = 0; i < 4; ++i) r.reply.actions().insert(r.reply.actions().end(), {base + float(i), base + float(i)});
    return r;
}

// the broker may call fn() on another thread than the test's (RequestsEarly... waits in std::async), so
// fn() appends under the mutex and the test waits for it with wait_for() (ThreadSanitizer found the test
// polling promises.empty() unsynchronised).
struct Source {
    std::mutex mutex;
    std::condition_variable cv;
    std::deque<std::promise<lit::InferResult>> promises;
    std::vector<uint64_t> seeds;  // of the observations the broker sent
    lit::ActionBroker::Request fn() {
        return [this](const lit::Observation& o) {
            std::lock_guard lock(mutex);
            seeds.push_back(o.seed);
            promises.emplace_back();
            cv.notify_all();
            return promises.back().get_future();
        };
    }
    void wait_for(size_t n) {
        std::unique_lock lock(mutex);
        cv.wait(lock, [&] { return promises.size() >= n; });
    }
};

lit::Observation obs_at(uint64_t tick) {
    lit::Observation o;
    o.seed = tick;
    return o;
}

float first(const std::optional<std::vector<float>>& a) { return a ? (*a)[0] : -1.0f; }

TEST(Broker, RequestsEarlyAndBlendsOverlappingChunks) {
    Source src;
    lit::ActionBroker b(src.fn(), {.replan_threshold = 0.5, .blend = true, .new_weight = 0.7f});
    // tick 0: nothing queued, so it requests and waits
    auto f0 = std::async(std::launch::async, [&] { return b.next(obs_at(0), 10s); });
    src.wait_for(1);
    src.promises[0].set_value(chunk(0));
    EXPECT_EQ(first(f0.get()), 0.0f);
    EXPECT_EQ(first(b.next(obs_at(1), 0ms)), 1.0f);  // 3 left > 0.5 * 4: no request
    EXPECT_EQ(src.promises.size(), 1u);
    EXPECT_EQ(first(b.next(obs_at(2), 0ms)), 2.0f);  // 2 left: asks for the next chunk, does not wait for it
    ASSERT_EQ(src.promises.size(), 2u);
    EXPECT_EQ(src.seeds.back(), 2u);  // with the current observation
    EXPECT_TRUE(b.requesting());
    src.promises[1].set_value(chunk(10));  // covers ticks 2..5
    // tick 3: the new chunk's action for tick 2 is stale; its tick-3 action blends with the queued one
    EXPECT_FLOAT_EQ(first(b.next(obs_at(3), 0ms)), 0.3f * 3 + 0.7f * 11);
    EXPECT_EQ(first(b.next(obs_at(4), 0ms)), 12.0f);
    EXPECT_EQ(src.promises.size(), 3u);  // one action left after tick 4 was taken: asked again
    EXPECT_EQ(b.tick(), 5u);
}

TEST(Broker, WithoutBlendingTheNewChunkReplacesTheQueue) {
    Source src;
    lit::ActionBroker b(src.fn(), {.replan_threshold = 0.5, .blend = false});
    b.next(obs_at(0), 0ms);
    src.promises[0].set_value(chunk(0));
    EXPECT_EQ(first(b.next(obs_at(0), 1s)), 0.0f);
    EXPECT_EQ(first(b.next(obs_at(1), 0ms)), 1.0f);
    EXPECT_EQ(first(b.next(obs_at(2), 0ms)), 2.0f);
    src.promises[1].set_value(chunk(10));
    EXPECT_EQ(first(b.next(obs_at(3), 0ms)), 11.0f);
}

TEST(Broker, FailuresAndSlowServersGiveNoActionThenRecover) {
    Source src;
    lit::ActionBroker b(src.fn());
    EXPECT_FALSE(b.next(obs_at(0), 1ms));  // nothing arrived in time
    lit::InferResult busy;
    busy.reply.status(lit::msg::BUSY);
    busy.reply.message("queue full");
    src.promises[0].set_value(busy);
    EXPECT_FALSE(b.next(obs_at(0), 1ms));  // the failure is taken, and it asks again at once
    EXPECT_EQ(b.last_error(), "BUSY: queue full");
    ASSERT_EQ(src.promises.size(), 2u);
    src.promises[1].set_value(chunk(5));
    EXPECT_EQ(first(b.next(obs_at(0), 1s)), 5.0f);
    EXPECT_EQ(b.last_error(), "");
}

}  // namespace
