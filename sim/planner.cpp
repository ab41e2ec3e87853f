#include "planner.h"

#include <stdexcept>

namespace lit::sim {

lit::Observation to_observation(const Obs& obs, const std::string& instruction, uint64_t seed) {
    lit::Observation o;
    o.images = {{"agentview", lit::ImageEncoding::raw_rgb8, obs.size, obs.size, obs.agentview},
                {"wrist", lit::ImageEncoding::raw_rgb8, obs.size, obs.size, obs.wrist}};
    o.instruction = instruction;
    auto s = obs.state();
    o.state.assign(s.begin(), s.end());
    o.seed = seed;
    return o;
}

std::vector<Action> to_actions(const float* chunk, int horizon, int action_dim) {
    if (action_dim != 7) throw std::runtime_error("the policy's action_dim is " + std::to_string(action_dim) + ", not 7");
    std::vector<Action> out(horizon);
    for (int h = 0; h < horizon; ++h)
        for (int i = 0; i < 7; ++i) out[h][i] = chunk[h * action_dim + i];
    return out;
}

}  // namespace lit::sim
