#include "remote.h"

#include <algorithm>
#include <numeric>
#include <stdexcept>

namespace lit::sim {

void LatencyLog::add(const lit::InferResult& r) {
    const auto& t = r.reply.timings();
    std::lock_guard lock(mutex_);
    round_trip_ms_.push_back(r.latency_ms);
    server_ms_.push_back(t.queue_ms() + t.preprocess_ms() + t.inference_ms());
    batch_size_.push_back(t.batch_size());
}

nlohmann::json LatencyLog::summary() const {
    std::lock_guard lock(mutex_);
    auto percentiles = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        auto at = [&](double q) { return v.empty() ? 0.0 : v[std::min(v.size() - 1, size_t(q * double(v.size())))]; };
        return nlohmann::json{{"p50_ms", at(0.5)}, {"p90_ms", at(0.9)}, {"p99_ms", at(0.99)}};
    };
    const double mean_batch =
        batch_size_.empty() ? 0.0 : std::accumulate(batch_size_.begin(), batch_size_.end(), 0.0) / double(batch_size_.size());
    return {{"requests", round_trip_ms_.size()},
            {"round_trip", percentiles(round_trip_ms_)},
            {"server", percentiles(server_ms_)},
            {"mean_batch_size", mean_batch}};
}

ClientPlanner::ClientPlanner(std::unique_ptr<lit::Client> client, LatencyLog* log)
    : ask_([c = std::shared_ptr<lit::Client>(std::move(client))](const lit::Observation& o) { return c->infer(o); }),
      log_(log) {}

ClientPlanner::ClientPlanner(std::unique_ptr<lit::OpenpiClient> client, LatencyLog* log)
    : ask_([c = std::shared_ptr<lit::OpenpiClient>(std::move(client))](const lit::Observation& o) { return c->infer(o); }),
      log_(log) {}

std::vector<Action> ClientPlanner::plan(const Obs& obs, const std::string& instruction) {
    lit::InferResult r = ask_(to_observation(obs, instruction, seed_ * 100003 + calls_++));
    if (log_ && r.ok()) log_->add(r);
    if (!r.ok())
        throw std::runtime_error(std::string("lit-server: ") + lit::wire::to_string(r.reply.status()) + ": " +
                                 r.reply.message());
    version_ = r.reply.version();
    return to_actions(r.reply.actions().data(), int(r.reply.horizon()), int(r.reply.action_dim()));
}

}  // namespace lit::sim
