// batcher.h - dynamic batching with Triton's semantics, across all clients.
//
// A batch holds requests of one model. It goes to a worker as soon as max_batch_size requests of that
// model wait, or when its oldest request has waited max_queue_delay. The queue is bounded: submit()
// refuses when max_queue_size requests wait (the caller answers BUSY). A request whose deadline passes
// while it waits is handed to on_expired instead of being computed. Both callbacks run on a worker thread
// with no lock held, so a slow batch never holds up arrivals.
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lit::server {

using Clock = std::chrono::steady_clock;

struct BatcherOptions {
    int max_batch_size = 8;
    std::chrono::microseconds max_queue_delay{500};
    size_t max_queue_size = 256;
    int instances = 1;  // worker threads, each running one batch at a time
};

template <class Job> class Batcher {
public:
    struct Item {
        std::string model;
        Clock::time_point arrival = Clock::now();
        Clock::time_point deadline = Clock::time_point::max();
        Job job;
    };
    using Run = std::function<void(std::vector<Item>&& batch)>;
    using Expired = std::function<void(Item&& item)>;

    Batcher(BatcherOptions o, Run run, Expired on_expired)
        : o_(o), run_(std::move(run)), expired_(std::move(on_expired)) {
        for (int i = 0; i < std::max(1, o_.instances); ++i) workers_.emplace_back([this] { work(); });
    }
    ~Batcher() { drain(); }
    Batcher(const Batcher&) = delete;
    Batcher& operator=(const Batcher&) = delete;

    // false when the queue is full or closed; the item is left untouched then.
    bool submit(Item& item) {
        {
            std::lock_guard lock(mutex_);
            if (closed_ || queue_.size() >= o_.max_queue_size) return false;
            queue_.push_back(std::move(item));
        }
        cv_.notify_one();
        return true;
    }

    // refuses new items, runs everything queued without waiting for the delay, joins the workers.
    void drain() {
        {
            std::lock_guard lock(mutex_);
            closed_ = true;
        }
        cv_.notify_all();
        for (auto& w : workers_)
            if (w.joinable()) w.join();
    }

    size_t depth() const {
        std::lock_guard lock(mutex_);
        return queue_.size();
    }
    const BatcherOptions& options() const { return o_; }

private:
    void work() {
        std::unique_lock lock(mutex_);
        for (;;) {
            const auto now = Clock::now();
            if (auto expired = take_expired(now); !expired.empty()) {
                lock.unlock();
                for (auto& item : expired) expired_(std::move(item));
                lock.lock();
                continue;
            }
            if (queue_.empty()) {
                if (closed_) return;
                cv_.wait(lock);
                continue;
            }
            const std::string model = queue_.front().model;
            const auto due = queue_.front().arrival + o_.max_queue_delay;
            const auto same = size_t(std::count_if(queue_.begin(), queue_.end(),
                                                   [&](const Item& i) { return i.model == model; }));
            if (same >= size_t(o_.max_batch_size) || now >= due || closed_) {
                std::vector<Item> batch = take_batch(model);
                lock.unlock();
                run_(std::move(batch));
                lock.lock();
                continue;
            }
            cv_.wait_until(lock, std::min(due, earliest_deadline()));
        }
    }

    std::vector<Item> take_expired(Clock::time_point now) {
        std::vector<Item> out;
        for (auto it = queue_.begin(); it != queue_.end();)
            if (it->deadline <= now) {
                out.push_back(std::move(*it));
                it = queue_.erase(it);
            } else {
                ++it;
            }
        return out;
    }

    // the oldest max_batch_size items of model, in arrival order.
    std::vector<Item> take_batch(const std::string& model) {
        std::vector<Item> batch;
        for (auto it = queue_.begin(); it != queue_.end() && batch.size() < size_t(o_.max_batch_size);)
            if (it->model == model) {
                batch.push_back(std::move(*it));
                it = queue_.erase(it);
            } else {
                ++it;
            }
        return batch;
    }

    Clock::time_point earliest_deadline() const {
        auto t = Clock::time_point::max();
        for (const auto& i : queue_) t = std::min(t, i.deadline);
        return t;
    }

    const BatcherOptions o_;
    const Run run_;
    const Expired expired_;
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    std::deque<Item> queue_;
    bool closed_ = false;
    std::vector<std::thread> workers_;
};

}  // namespace lit::server
