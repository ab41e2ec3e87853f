// expert.h - the scripted expert: hover, descend, close, lift, carry, descend, open, retreat, for every goal.
//
// It reads object poses from the simulator (privileged state) and draws its style from a seed: speed,
// hover and carry heights, grasp and place offsets and a little action noise. Closing and opening last until
// the fingers come to rest: the demonstrations never wait in place. A grasp that closes on nothing is opened,
// retreated from and tried again (collection makes such misses: collect_demos' slips).
//
// take_over() hands it an episode in progress (a policy's, for takeover demonstrations): it goes on from the
// first unmet goal and from whatever the gripper holds.
#pragma once

#include "planner.h"

namespace lit::sim {

class ExpertPlanner : public Planner {
public:
    ExpertPlanner(const Env& env, uint64_t seed) : env_(env), seed_(seed) {}
    void reset(const Episode& ep) override;
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override;
    // after reset(ep) and some steps by another planner: carry on from the episode's state now
    void take_over();

private:
    enum class Phase { hover, descend, close, lift, carry, lower, open, retreat, done };
    const Env& env_;
    uint64_t seed_;
    Rng rng_{0};
    const Task* task_ = nullptr;
    size_t goal_ = 0;
    Phase phase_ = Phase::hover;
    int phase_steps_ = 0;
    double speed_ = 0.6, hover_h_ = 0.08, carry_h_ = 0.12, noise_ = 0.02;
    bool regrasp_ = false;  // the last grasp closed on nothing: retreat, then the same goal again
    int regrasps_ = 0;      // of the current goal
    float last_fingers_ = 0;  // finger position at the previous step: closing and opening end when it settles
    std::array<float, 3> hold_{};  // where the gripper was when the phase began
    double grip_to_bottom_ = 0.02;  // grip point above the held object's bottom, measured after lifting
    double grasp_dx_ = 0, grasp_dy_ = 0, place_dx_ = 0, place_dy_ = 0, yaw_goal_ = 0;
    void next(Phase p);
};

}  // namespace lit::sim
