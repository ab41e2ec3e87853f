// remote.h - simulated robots as clients of lit-server: a Planner that asks over DDS (client library) or over
// openpi's WebSocket protocol.
//
//   auto dds = lit::wire::Participant::create(options);           // one participant shared by the robots
//   ClientPlanner p(std::make_unique<lit::Client>(lit::ClientOptions{.dds = options, .participant = dds}));
#pragma once

#include "planner.h"
#include "lit/client.h"
#include "lit/openpi_client.h"

#include <nlohmann/json.hpp>

#include <functional>
#include <memory>
#include <mutex>

namespace lit::sim {

// what the robots saw of the server: round trips, the server's own time, batch sizes; shared by all robots.
class LatencyLog {
public:
    void add(const lit::InferResult& r);
    // p50/p90/p99 of round trip and server time (queue + preprocess + inference), mean batch size
    nlohmann::json summary() const;

private:
    mutable std::mutex mutex_;
    std::vector<double> round_trip_ms_, server_ms_, batch_size_;
};

// asks a server for each chunk, over DDS (lit::Client) or openpi's WebSocket protocol (lit::OpenpiClient).
class ClientPlanner : public Planner {
public:
    using Ask = std::function<lit::InferResult(const lit::Observation&)>;
    explicit ClientPlanner(std::unique_ptr<lit::Client> client, LatencyLog* log = nullptr);
    explicit ClientPlanner(std::unique_ptr<lit::OpenpiClient> client, LatencyLog* log = nullptr);
    void reset(const Episode& ep) override { seed_ = ep.seed, calls_ = 0; }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override;
    std::string version() const override { return version_; }  // of the checkpoint that answered last

private:
    Ask ask_;
    std::string version_;
    LatencyLog* log_;
    uint64_t seed_ = 0, calls_ = 0;
};

}  // namespace lit::sim
