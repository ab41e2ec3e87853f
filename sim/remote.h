// remote.h - simulated robots as clients of lit-server: a Planner that asks over DDS (client library).
//
//   auto dds = lit::wire::Participant::create(options);           // one participant shared by the robots
//   ClientPlanner p(std::make_unique<lit::Client>(lit::ClientOptions{.dds = options, .participant = dds}));
#pragma once

#include "eval.h"
#include "lit/client.h"

#include <memory>

namespace lit::sim {

class ClientPlanner : public Planner {
public:
    explicit ClientPlanner(std::unique_ptr<lit::Client> client) : client_(std::move(client)) {}
    void reset(const Episode& ep) override { seed_ = ep.seed, calls_ = 0; }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override;

private:
    std::unique_ptr<lit::Client> client_;
    uint64_t seed_ = 0, calls_ = 0;
};

}  // namespace lit::sim
