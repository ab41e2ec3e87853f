// test_batcher: Triton semantics of the dynamic batcher, without DDS or a model.
#include "batcher.h"

#include <gtest/gtest.h>

#include <future>

namespace {

using namespace std::chrono_literals;
using lit::server::Batcher;
using lit::server::BatcherOptions;
using lit::server::Clock;
using B = Batcher<int>;

// records every batch and expiry; waits (bounded) until the expected number of jobs came out.
struct Recorder {
    std::mutex mutex;
    std::condition_variable cv;
    std::vector<std::vector<B::Item>> batches;
    std::vector<Clock::time_point> batch_times;  // when each batch reached the worker
    std::vector<int> expired;
    size_t done = 0;

    B::Run run() {
        return [this](std::vector<B::Item>&& b) {
            std::lock_guard lock(mutex);
            done += b.size();
            batch_times.push_back(Clock::now());
            batches.push_back(std::move(b));
            cv.notify_all();
        };
    }
    B::Expired on_expired() {
        return [this](B::Item&& i) {
            std::lock_guard lock(mutex);
            ++done;
            expired.push_back(i.job);
            cv.notify_all();
        };
    }
    bool wait_for(size_t n) {
        std::unique_lock lock(mutex);
        return cv.wait_for(lock, 10s, [&] { return done >= n; });
    }
};

bool submit(B& b, const std::string& model, int job, Clock::time_point deadline = Clock::time_point::max()) {
    B::Item item{model, Clock::now(), deadline, job};
    return b.submit(item);
}

TEST(Batcher, FullBatchGoesWithoutWaitingForTheDelay) {
    Recorder r;
    B b({.max_batch_size = 4, .max_queue_delay = std::chrono::hours(1), .max_queue_size = 64}, r.run(), r.on_expired());
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(submit(b, "m", i));
    ASSERT_TRUE(r.wait_for(4));  // with an hour of delay, only a full batch can have gone
    ASSERT_EQ(r.batches.size(), 1u);
    ASSERT_EQ(r.batches[0].size(), 4u);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(r.batches[0][i].job, i);  // arrival order
}

TEST(Batcher, LoneRequestGoesAfterTheDelay) {
    Recorder r;
    const auto delay = 150ms;
    B b({.max_batch_size = 8, .max_queue_delay = delay, .max_queue_size = 64}, r.run(), r.on_expired());
    ASSERT_TRUE(submit(b, "m", 7));
    ASSERT_TRUE(r.wait_for(1));
    ASSERT_EQ(r.batches.size(), 1u);
    EXPECT_EQ(r.batches[0].size(), 1u);
    // never early (a lower bound holds on any machine, however loaded); lateness is not asserted
    EXPECT_GE(r.batch_times[0] - r.batches[0][0].arrival, delay);
}

TEST(Batcher, BatchesNeverMixModelsAndRespectTheMaximum) {
    Recorder r;
    B b({.max_batch_size = 3, .max_queue_delay = std::chrono::hours(1), .max_queue_size = 64}, r.run(), r.on_expired());
    for (int i = 0; i < 7; ++i) ASSERT_TRUE(submit(b, i % 2 ? "b" : "a", i));  // a: 0 2 4 6, b: 1 3 5
    ASSERT_TRUE(r.wait_for(6));  // one full batch of each
    b.drain();                   // the rest goes at once
    ASSERT_TRUE(r.wait_for(7));
    size_t total = 0;
    for (const auto& batch : r.batches) {
        ASSERT_LE(batch.size(), 3u);
        for (const auto& item : batch) EXPECT_EQ(item.model, batch.front().model);
        total += batch.size();
    }
    EXPECT_EQ(total, 7u);
    EXPECT_EQ(r.batches.size(), 3u);
}

TEST(Batcher, FullQueueRefuses) {
    Recorder r;
    B b({.max_batch_size = 16, .max_queue_delay = std::chrono::hours(1), .max_queue_size = 2}, r.run(), r.on_expired());
    EXPECT_TRUE(submit(b, "m", 1));
    EXPECT_TRUE(submit(b, "m", 2));
    EXPECT_FALSE(submit(b, "m", 3));  // the caller answers BUSY
    EXPECT_EQ(b.depth(), 2u);
    b.drain();  // queued work still runs
    ASSERT_TRUE(r.wait_for(2));
    EXPECT_EQ(r.batches.size(), 1u);
    EXPECT_FALSE(submit(b, "m", 4));  // closed
}

TEST(Batcher, ExpiredRequestIsNotComputed) {
    Recorder r;
    B b({.max_batch_size = 16, .max_queue_delay = std::chrono::hours(1), .max_queue_size = 8}, r.run(), r.on_expired());
    ASSERT_TRUE(submit(b, "m", 1, Clock::now() + 20ms));
    ASSERT_TRUE(submit(b, "m", 2));
    ASSERT_TRUE(r.wait_for(1));
    EXPECT_EQ(r.expired, std::vector<int>{1});
    EXPECT_TRUE(r.batches.empty());
    b.drain();
    ASSERT_TRUE(r.wait_for(2));
    ASSERT_EQ(r.batches.size(), 1u);
    EXPECT_EQ(r.batches[0][0].job, 2);
}

TEST(Batcher, ConcurrentSubmittersAllServedExactlyOnce) {
    Recorder r;
    B b({.max_batch_size = 5, .max_queue_delay = 1ms, .max_queue_size = 10000, .instances = 2}, r.run(),
        r.on_expired());
    std::vector<std::thread> producers;
    for (int t = 0; t < 4; ++t)
        producers.emplace_back([&, t] {
            for (int i = 0; i < 250; ++i) ASSERT_TRUE(submit(b, "m", t * 1000 + i));
        });
    for (auto& p : producers) p.join();
    ASSERT_TRUE(r.wait_for(1000));
    std::vector<int> seen;
    for (const auto& batch : r.batches) {
        EXPECT_LE(batch.size(), 5u);
        for (const auto& i : batch) seen.push_back(i.job);
    }
    std::sort(seen.begin(), seen.end());
    EXPECT_EQ(std::adjacent_find(seen.begin(), seen.end()), seen.end());
    EXPECT_EQ(seen.size(), 1000u);
}

}  // namespace
