#include "remote.h"

#include <stdexcept>

namespace lit::sim {

std::vector<Action> ClientPlanner::plan(const Obs& obs, const std::string& instruction) {
    lit::InferResult r = client_->infer(to_observation(obs, instruction, seed_ * 100003 + calls_++));
    if (!r.ok())
        throw std::runtime_error(std::string("lit-server: ") + lit::wire::to_string(r.reply.status()) + ": " +
                                 r.reply.message());
    return to_actions(r.reply.actions().data(), int(r.reply.horizon()), int(r.reply.action_dim()));
}

}  // namespace lit::sim
