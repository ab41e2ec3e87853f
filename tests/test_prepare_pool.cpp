// test_prepare_pool: the server's preparation stage is fair across clients (round-robin, one job of a client at a
// time), bounded per client and in all, and drains; without DDS or a model.
#include "prepare_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace std::chrono_literals;
using lit::server::PreparePool;
using lit::server::PreparePoolOptions;

struct Job {
    std::string client;
    int n = 0;
};

// jobs record their order and concurrency; a job whose client is held blocks until released.
struct Recorder {
    std::mutex mutex;
    std::condition_variable cv;
    std::vector<std::string> order;  // "A1", "B1", ... in the order they started
    std::map<std::string, int> running, most_running;  // by client
    std::set<std::string> held;
    size_t finished = 0;

    PreparePool<Job>::Run run() {
        return [this](Job&& j) {
            std::unique_lock lock(mutex);
            order.push_back(j.client + std::to_string(j.n));
            most_running[j.client] = std::max(most_running[j.client], ++running[j.client]);
            cv.notify_all();
            cv.wait(lock, [&] { return !held.count(j.client); });
            --running[j.client];
            ++finished;
            cv.notify_all();
        };
    }
    void release(const std::string& client) {
        std::lock_guard lock(mutex);
        held.erase(client);
        cv.notify_all();
    }
    bool wait_started(size_t n) {
        std::unique_lock lock(mutex);
        return cv.wait_for(lock, 5s, [&] { return order.size() >= n; });
    }
    bool wait_finished(size_t n) {
        std::unique_lock lock(mutex);
        return cv.wait_for(lock, 5s, [&] { return finished >= n; });
    }
};

bool submit(PreparePool<Job>& pool, const std::string& client, int n) {
    Job j{client, n};
    return pool.submit(client, j);
}

TEST(PreparePool, ClientsTakeTurnsWhateverTheirBacklog) {
    Recorder rec;
    rec.held = {"A"};
    PreparePool<Job> pool({.threads = 1, .max_per_client = 16, .max_waiting = 64}, rec.run());
    for (int n = 1; n <= 4; ++n) ASSERT_TRUE(submit(pool, "A", n));  // A1 runs (held), A2-A4 wait
    ASSERT_TRUE(rec.wait_started(1));
    ASSERT_TRUE(submit(pool, "B", 1));
    ASSERT_TRUE(submit(pool, "C", 1));
    ASSERT_TRUE(submit(pool, "B", 2));
    EXPECT_EQ(pool.depth(), 6u);  // A1 is being prepared, not waiting
    rec.release("A");
    ASSERT_TRUE(rec.wait_finished(7));
    // B and C came while A1 ran and A had three more waiting: they are served before A's backlog, one each turn
    EXPECT_EQ(rec.order, (std::vector<std::string>{"A1", "B1", "C1", "A2", "B2", "A3", "A4"}));
    EXPECT_EQ(pool.depth(), 0u);
}

TEST(PreparePool, AClientHoldsOneThreadAndTheOthersGetTheRest) {
    Recorder rec;
    rec.held = {"flood"};
    PreparePool<Job> pool({.threads = 2, .max_per_client = 16, .max_waiting = 64}, rec.run());
    for (int n = 1; n <= 8; ++n) ASSERT_TRUE(submit(pool, "flood", n));
    ASSERT_TRUE(rec.wait_started(1));
    // the flood's first job blocks one thread; its others wait, so the second thread is free for anyone else
    for (int n = 1; n <= 5; ++n) {
        ASSERT_TRUE(submit(pool, "robot", n));
        ASSERT_TRUE(rec.wait_finished(size_t(n))) << "robot's job " << n << " waited behind the flood";
    }
    {
        std::lock_guard lock(rec.mutex);
        EXPECT_EQ(rec.order.size(), 6u);  // flood1 and robot1-5: no second flood job started
        EXPECT_EQ(rec.most_running["flood"], 1);
    }
    rec.release("flood");
    ASSERT_TRUE(rec.wait_finished(13));
    std::lock_guard lock(rec.mutex);
    EXPECT_EQ(rec.most_running["flood"], 1);  // never two of its jobs at once, though a thread was free
}

TEST(PreparePool, BoundsPerClientAndInAllRefuseAndLeaveTheJob) {
    Recorder rec;
    rec.held = {"A", "B"};
    PreparePool<Job> pool({.threads = 1, .max_per_client = 2, .max_waiting = 3}, rec.run());
    ASSERT_TRUE(submit(pool, "A", 1));
    ASSERT_TRUE(rec.wait_started(1));  // A1 runs: A may have 2 more waiting
    EXPECT_TRUE(submit(pool, "A", 2));
    EXPECT_TRUE(submit(pool, "A", 3));
    Job refused{"A", 4};
    EXPECT_FALSE(pool.submit("A", refused));
    EXPECT_EQ(refused.client, "A");  // left as it was, for the caller's BUSY reply
    EXPECT_EQ(refused.n, 4);
    EXPECT_TRUE(submit(pool, "B", 1));   // another client still gets in: 3 waiting in all
    EXPECT_FALSE(submit(pool, "C", 1));  // the pool's bound
    EXPECT_EQ(pool.depth(), 3u);
    rec.release("A");
    rec.release("B");
    ASSERT_TRUE(rec.wait_finished(4));
    EXPECT_TRUE(submit(pool, "C", 2));  // room again
    ASSERT_TRUE(rec.wait_finished(5));
}

TEST(PreparePool, DrainRunsEveryWaitingJobThenRefuses) {
    std::atomic<int> ran{0};
    PreparePool<Job> pool({.threads = 2, .max_per_client = 64, .max_waiting = 256}, [&](Job&&) {
        std::this_thread::sleep_for(1ms);
        ++ran;
    });
    for (int n = 0; n < 40; ++n) ASSERT_TRUE(submit(pool, n % 3 ? "A" : "B", n));
    pool.drain();
    EXPECT_EQ(ran.load(), 40);
    EXPECT_FALSE(submit(pool, "A", 99));
    EXPECT_EQ(pool.depth(), 0u);
}

}  // namespace
