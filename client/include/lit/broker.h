// lit/broker.h - hands out one action per control tick from the current chunk and asks for the next chunk
// early (openpi's action broker, LeRobot's async threshold), optionally blending overlapping chunks.
//
//   lit::ActionBroker broker(client, {.replan_threshold = 0.5});
//   every tick:  if (auto a = broker.next(current_obs, 100ms)) robot.apply(*a);
//
// A chunk requested at tick t covers ticks t .. t+H-1. When at most replan_threshold * H actions are left,
// the next chunk is requested with the current observation; the robot keeps executing the old chunk
// meanwhile. When the new chunk arrives, its actions for ticks already executed are skipped and those
// overlapping still-queued actions are blended: a = (1 - new_weight) * old + new_weight * new.
#pragma once

#include "lit/client.h"

#include <deque>
#include <functional>

namespace lit {

struct BrokerOptions {
    double replan_threshold = 0.5;  // LeRobot's default
    bool blend = true;              // false: the new chunk replaces the queued actions
    float new_weight = 0.7f;        // LeRobot's aggregate: 0.3 old + 0.7 new
};

class ActionBroker {
public:
    using Request = std::function<std::future<InferResult>(const Observation&)>;
    ActionBroker(Client& client, BrokerOptions options = {});
    ActionBroker(Request request, BrokerOptions options = {});  // any chunk source (tests, simulators)

    // the action for this tick. Waits up to `wait` only when nothing is queued (the first tick, or a server
    // slower than the chunk). nullopt when no action came in time or the request failed (see last_error()).
    std::optional<std::vector<float>> next(const Observation& obs, std::chrono::milliseconds wait);

    uint64_t tick() const { return tick_; }  // ticks handed out so far
    size_t queued() const { return queue_.size(); }
    bool requesting() const { return pending_.valid(); }
    const std::string& last_error() const { return error_; }

private:
    void merge(InferResult result, uint64_t chunk_tick);

    Request request_;
    BrokerOptions o_;
    std::deque<std::vector<float>> queue_;  // queue_[i] is the action of tick tick_ + i
    uint64_t tick_ = 0;
    std::future<InferResult> pending_;
    uint64_t pending_tick_ = 0;
    size_t horizon_ = 0;  // of the last chunk; 0 before the first
    std::string error_;
};

}  // namespace lit
