// broker.cpp - the action queue of one robot.
#include "lit/broker.h"

namespace lit {

ActionBroker::ActionBroker(Client& client, BrokerOptions options)
    : ActionBroker([&client](const Observation& obs) { return client.infer_async(obs); }, options) {}

ActionBroker::ActionBroker(Request request, BrokerOptions options) : request_(std::move(request)), o_(options) {}

std::optional<std::vector<float>> ActionBroker::next(const Observation& obs, std::chrono::milliseconds wait) {
    if (pending_.valid() && pending_.wait_for(std::chrono::seconds(0)) == std::future_status::ready)
        merge(pending_.get(), pending_tick_);
    if (!pending_.valid() && double(queue_.size()) <= o_.replan_threshold * double(horizon_)) {
        pending_ = request_(obs);
        pending_tick_ = tick_;
    }
    if (queue_.empty() && pending_.valid() && pending_.wait_for(wait) == std::future_status::ready)
        merge(pending_.get(), pending_tick_);
    if (queue_.empty()) return std::nullopt;
    auto action = std::move(queue_.front());
    queue_.pop_front();
    ++tick_;
    return action;
}

void ActionBroker::merge(InferResult result, uint64_t chunk_tick) {
    const msg::Reply& r = result.reply;
    if (!result.ok()) {
        error_ = std::string(wire::to_string(r.status())) + ": " + r.message();
        return;
    }
    error_.clear();
    const size_t H = r.horizon(), A = r.action_dim();
    horizon_ = H;
    if (!o_.blend) queue_.clear();
    // chunk action i is for tick chunk_tick + i; the ones before tick_ were already executed
    for (size_t i = size_t(tick_ - chunk_tick), k = 0; i < H; ++i, ++k) {
        std::vector<float> a(r.actions().begin() + std::ptrdiff_t(i * A), r.actions().begin() + std::ptrdiff_t((i + 1) * A));
        if (k < queue_.size()) {
            for (size_t j = 0; j < A; ++j) queue_[k][j] = (1 - o_.new_weight) * queue_[k][j] + o_.new_weight * a[j];
        } else {
            queue_.push_back(std::move(a));
        }
    }
}

}  // namespace lit
