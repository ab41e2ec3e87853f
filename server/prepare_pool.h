// prepare_pool.h - the requests' own work (decoding, resizing, tokenising) before they queue for a batch, fair
// across clients, so that no request's preprocessing ever runs on a batch worker and holds up a batch of others.
//
// Each client has its own FIFO of waiting jobs. `threads` workers serve the clients round-robin, and a client has
// at most one job being prepared at a time: a client flooding slow-to-decode requests occupies one worker while
// every other client's next request goes to another (with as many flooders as workers, a request waits for at
// most one preparation to finish, then its client's turn comes). submit() refuses a job when its client already
// has max_per_client waiting or max_waiting wait in all (the caller answers BUSY). The job runs on a worker with
// no lock held.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lit::server {

struct PreparePoolOptions {
    int threads = 2;
    size_t max_per_client = 32;
    size_t max_waiting = 256;
};

template <class Job> class PreparePool {
public:
    using Run = std::function<void(Job&& job)>;

    PreparePool(PreparePoolOptions o, Run run) : o_(o), run_(std::move(run)) {
        for (int i = 0; i < std::max(1, o_.threads); ++i) workers_.emplace_back([this] { work(); });
    }
    ~PreparePool() { drain(); }
    PreparePool(const PreparePool&) = delete;
    PreparePool& operator=(const PreparePool&) = delete;

    // false when the client's or the pool's bound is reached or the pool is closed; the job is left untouched then.
    bool submit(const std::string& client, Job& job) {
        {
            std::lock_guard lock(mutex_);
            auto& c = clients_[client];
            if (closed_ || waiting_ >= o_.max_waiting || c.jobs.size() >= o_.max_per_client) {
                if (c.jobs.empty() && !c.busy) clients_.erase(client);
                return false;
            }
            if (c.jobs.empty() && !c.busy) ready_.push_back(client);
            c.jobs.push_back(std::move(job));
            ++waiting_;
        }
        cv_.notify_one();
        return true;
    }

    // refuses new jobs, runs every waiting one, joins the workers.
    void drain() {
        {
            std::lock_guard lock(mutex_);
            closed_ = true;
        }
        cv_.notify_all();
        for (auto& w : workers_)
            if (w.joinable()) w.join();
    }

    // jobs waiting, not counting those being prepared
    size_t depth() const {
        std::lock_guard lock(mutex_);
        return waiting_;
    }

private:
    struct Client {
        std::deque<Job> jobs;
        bool busy = false;  // one of its jobs is being prepared
    };

    void work() {
        std::unique_lock lock(mutex_);
        for (;;) {
            if (ready_.empty()) {
                if (closed_ && waiting_ == 0) return;
                cv_.wait(lock);
                continue;
            }
            // ready_ holds each client with a waiting job and none being prepared, in turn order
            const std::string name = std::move(ready_.front());
            ready_.pop_front();
            Client& c = clients_[name];  // map nodes stay put, and a busy client is erased by no one else
            Job job = std::move(c.jobs.front());
            c.jobs.pop_front();
            c.busy = true;
            --waiting_;
            lock.unlock();
            run_(std::move(job));
            lock.lock();
            c.busy = false;
            if (c.jobs.empty()) clients_.erase(name);
            else {
                ready_.push_back(name);  // behind every client that waited meanwhile
                cv_.notify_one();
            }
            if (closed_ && waiting_ == 0) cv_.notify_all();  // the others may stop
        }
    }

    const PreparePoolOptions o_;
    const Run run_;
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    std::map<std::string, Client> clients_;  // clients with a job waiting or being prepared
    std::deque<std::string> ready_;
    size_t waiting_ = 0;
    bool closed_ = false;
    std::vector<std::thread> workers_;
};

}  // namespace lit::server
