// planner.h - what decides a robot's actions (the scripted expert, a checkpoint in process, a client of
// lit-server), and the conversions between the simulator's observation/actions and the engine's.
#pragma once

#include "env.h"
#include "tasks.h"

#include "lit/observation.h"

#include <string>
#include <vector>

namespace lit::sim {

// turns an observation into a chunk of actions; the loop executes the first n_exec of them, then asks again.
class Planner {
public:
    virtual ~Planner() = default;
    virtual void reset(const Episode& ep) = 0;
    virtual std::vector<Action> plan(const Obs& obs, const std::string& instruction) = 0;
    // which policy answered the last plan (a checkpoint's content hash), "" when it has none (the expert)
    virtual std::string version() const { return ""; }
};

// the engine's observation of one step: both cameras as raw RGB (borrowing obs's bytes), the 8-D state.
lit::Observation to_observation(const Obs& obs, const std::string& instruction, uint64_t seed);
// a temporary Obs would die before the observation is sent (a use-after-free ASan caught in a test): refused.
lit::Observation to_observation(Obs&& obs, const std::string& instruction, uint64_t seed) = delete;
// a (horizon, action_dim) row-major chunk as actions.
std::vector<Action> to_actions(const float* chunk, int horizon, int action_dim);

}  // namespace lit::sim
