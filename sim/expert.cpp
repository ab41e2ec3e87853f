#include "expert.h"

#include <algorithm>
#include <cmath>

namespace lit::sim {

namespace {

constexpr double reach_tol = 0.008, yaw_tol = 0.05;
constexpr int phase_timeout = 80;  // a blocked phase gives way rather than stalling the episode
// closing and opening end once the fingers stop moving, not after a fixed wait: a demonstration that waits with
// the fingers at rest shows the same observation labelled "stay" and "go on", and a policy imitating it stays
// put for ever (the stall in docs/results.md, 79 of 95 failures of the three-leg default)
constexpr double finger_settled = 0.0005;  // finger travel per step (m) below which the fingers are at rest
constexpr int min_grip_steps = 2, max_grip_steps = 12;
// fingers at rest this closed hold nothing (a cube or cylinder stops them near 0.02-0.025): open, rise, try again
constexpr double empty_grip = 0.037;
constexpr int max_regrasps = 3;  // per goal
constexpr double low_grip = 0.06;   // a grip point below this height (m above the table) is among the objects

double wrap_quarter(double yaw) {  // a cube looks the same every 90 degrees
    return yaw - M_PI / 2 * std::round(yaw / (M_PI / 2));
}

}  // namespace

void ExpertPlanner::reset(const Episode& ep) {
    rng_ = Rng(seed_ * 0x9E3779B97F4A7C15ull + ep.seed);
    task_ = ep.task;
    goal_ = 0;
    regrasp_ = false;
    regrasps_ = 0;
    speed_ = rng_.uniform(0.25, 0.5);
    hover_h_ = rng_.uniform(0.06, 0.1);
    carry_h_ = rng_.uniform(0.06, 0.1);
    next(Phase::hover);
}

void ExpertPlanner::take_over() {
    goal_ = 0;
    while (goal_ < task_->goals.size() && goal_met(env_, *task_, task_->goals[goal_])) ++goal_;
    regrasps_ = 0;
    regrasp_ = false;
    if (goal_ == task_->goals.size()) return next(Phase::done);
    const Goal& g = task_->goals[goal_];
    const Object& obj = task_->object(g.object);
    const float fingers = env_.observe_state().gripper[0];
    if (fingers < held_fingers) {  // open (or nearly): go for the object
        const auto grip = env_.observe_state().ee_pos;
        const Pose p = env_.object_pose(g.object);
        next(Phase::hover);  // draws this grasp's offsets and yaw
        if (std::hypot(grip[0] - p.pos[0], grip[1] - p.pos[1]) < reach_tol * 2 && grip[2] < p.pos[2] + hover_h_)
            next(Phase::descend);  // already above it, on the way down
        else if (grip[2] < low_grip)
            regrasp_ = true, next(Phase::retreat);  // down among the objects: rise before crossing the table
        return;
    }
    if (env_.touches_gripper(g.object)) {  // the goal's object is in the fingers: lift it, or carry it on
        const Pose p = env_.object_pose(g.object);
        const bool lifted = p.pos[2] - obj.half_height() > 0.01;
        next(lifted ? Phase::carry : Phase::lift);
        grip_to_bottom_ = env_.observe_state().ee_pos[2] - (p.pos[2] - obj.half_height());
        return;
    }
    // closed on nothing or on another object: let go, rise, then the goal from above
    regrasp_ = true;
    next(Phase::open);
}

void ExpertPlanner::next(Phase p) {
    phase_ = p;
    phase_steps_ = 0;
    hold_ = env_.observe_state().ee_pos;
    last_fingers_ = env_.observe_state().gripper[0];
    if (p != Phase::hover) return;
    const Goal& g = task_->goals[goal_];
    const Object& target = task_->object(g.target);
    grasp_dx_ = rng_.uniform(-0.004, 0.004);
    grasp_dy_ = rng_.uniform(-0.004, 0.004);
    double r = 0.3 * target.xy_tolerance();
    place_dx_ = rng_.uniform(-r, r);
    place_dy_ = rng_.uniform(-r, r);
    Pose obj = env_.object_pose(g.object);
    yaw_goal_ = task_->object(g.object).shape == Shape::cube ? wrap_quarter(obj.yaw) : env_.observe_state().ee_ori[2];
}

std::vector<Action> ExpertPlanner::plan(const Obs& obs, const std::string&) {
    if (phase_ == Phase::done) return {Action{0, 0, 0, 0, 0, 0, -1}};
    // the step that finds the fingers at rest already lifts (retreats): no two alike observations, one "stay"
    const bool fingers_at_rest = (phase_steps_ >= min_grip_steps && std::abs(obs.gripper[0] - last_fingers_) < finger_settled) ||
                                 phase_steps_ >= max_grip_steps;
    last_fingers_ = obs.gripper[0];
    if (phase_ == Phase::close && fingers_at_rest) {
        regrasp_ = obs.gripper[0] > empty_grip && regrasps_ < max_regrasps;  // closed on nothing: the grasp missed
        regrasps_ += regrasp_;
        next(regrasp_ ? Phase::open : Phase::lift);
    }
    if (phase_ == Phase::open && fingers_at_rest) next(Phase::retreat);
    const Goal& g = task_->goals[goal_];
    const Object& obj = task_->object(g.object);
    const Object& target = task_->object(g.target);
    Pose p = env_.object_pose(g.object), q = env_.object_pose(g.target);
    double support = q.pos[2] - target.half_height() + target.support_top();
    double carry_z = support + 2 * obj.half_height() + carry_h_;
    Vec3 w;
    switch (phase_) {
    case Phase::hover: w = {p.pos[0] + grasp_dx_, p.pos[1] + grasp_dy_, p.pos[2] + hover_h_}; break;
    case Phase::descend: w = {p.pos[0] + grasp_dx_, p.pos[1] + grasp_dy_, std::max(p.pos[2], 0.015)}; break;
    case Phase::lift: w = {hold_[0], hold_[1], carry_z}; break;
    case Phase::carry: w = {q.pos[0] + place_dx_, q.pos[1] + place_dy_, carry_z}; break;
    case Phase::lower: w = {q.pos[0] + place_dx_, q.pos[1] + place_dy_, support + grip_to_bottom_ + 0.012}; break;
    case Phase::retreat: w = {hold_[0], hold_[1], hold_[2] + 0.08}; break;
    default: w = {hold_[0], hold_[1], hold_[2]}; break;  // close, open: stay put
    }
    double err[3] = {w[0] - obs.ee_pos[0], w[1] - obs.ee_pos[1], w[2] - obs.ee_pos[2]};
    double dist = std::sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]);
    double yaw_err = phase_ == Phase::hover || phase_ == Phase::descend ? yaw_goal_ - obs.ee_ori[2] : 0;

    Action a{};
    bool cruising = phase_ == Phase::hover || phase_ == Phase::carry;
    // slower near contact: descending onto an object and setting one down
    double v = phase_ == Phase::descend || phase_ == Phase::lower ? std::min(speed_, 0.2) : speed_;
    // a lift starts gently (a quarter of the speed, then a half, three quarters): the grip firms up meanwhile, so a
    // policy that lifts a step or two early does not pull the object out of fingers still closing
    if (phase_ == Phase::lift) v *= std::min(1.0, (phase_steps_ + 1) / 4.0);
    for (int i = 0; i < 3; ++i)
        a[i] = float(std::clamp(0.8 * err[i] / max_delta_pos, -v, v) + (cruising ? noise_ * rng_.normal() : 0));
    a[5] = float(std::clamp(0.8 * yaw_err / max_delta_rot, -speed_, speed_));
    bool closed = phase_ == Phase::close || phase_ == Phase::lift || phase_ == Phase::carry || phase_ == Phase::lower;
    a[6] = closed ? 1.f : -1.f;

    ++phase_steps_;
    bool timeout = phase_steps_ > phase_timeout;
    switch (phase_) {
    case Phase::hover:
        if ((dist < reach_tol && std::abs(yaw_err) < yaw_tol) || timeout) next(Phase::descend);
        break;
    case Phase::descend:
        if (dist < reach_tol * 0.75 || timeout) next(Phase::close);
        break;
    case Phase::lift:
        if (std::abs(err[2]) < reach_tol * 2 || timeout) {
            grip_to_bottom_ = obs.ee_pos[2] - (p.pos[2] - obj.half_height());
            next(Phase::carry);
        }
        break;
    case Phase::carry:
        if (dist < reach_tol || timeout) next(Phase::lower);
        break;
    case Phase::lower:
        if (dist < reach_tol * 0.75 || timeout) next(Phase::open);
        break;
    case Phase::retreat:
        if (dist < reach_tol * 2 || timeout) {
            if (regrasp_) {  // the same goal again, from above wherever the object is now
                regrasp_ = false;
                next(Phase::hover);
                break;
            }
            ++goal_;
            regrasps_ = 0;
            next(goal_ < task_->goals.size() ? Phase::hover : Phase::done);
        }
        break;
    case Phase::close:
    case Phase::open:  // end above, when the fingers are at rest
    case Phase::done: break;
    }
    return {a};
}

}  // namespace lit::sim
