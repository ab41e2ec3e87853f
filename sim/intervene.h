// intervene.h - counterfactual interventions (paper Fig. 5): one episode's layout and start pose rolled out as it
// is and with one thing changed at a time, the grip point's path recorded, and how far each path strays from
// the clean one.
//
//   Env env(64);
//   auto runs = intervene(env, find_task("goal_red_cube_plate"), seed, planner, /*n_exec=*/4);
//   plot_trajectories(runs, "fig5.png");
#pragma once

#include "eval.h"

#include <array>
#include <string>
#include <vector>

namespace lit::sim {

struct Intervention {
    std::string name;  // clean, distractor, blur, goal
    Episode ep;
};

// the clean episode and its interventions: one distractor object on a free spot (layout's distractor rule),
// the agentview gaussian-blurred (sensor noise level 3), and the instruction of another task with the same
// objects (the goal changed, the scene and state not; judged by that task's goals). The last is left out for
// a task no other task shares its objects with.
std::vector<Intervention> interventions(const Task& task, uint64_t seed);

struct Trajectory {
    std::string name, instruction;
    EpisodeResult result;
    std::vector<std::array<float, 3>> grip;  // grip point at each control step
};

// every intervention rolled out in env by the planner (reset per rollout), in the order of interventions().
std::vector<Trajectory> intervene(Env& env, const Task& task, uint64_t seed, Planner& planner, int n_exec);

// mean over control steps of the distance between the two grip points (m), the shorter path held at its end.
double trajectory_distance(const Trajectory& a, const Trajectory& b);

// top view (x, y) and side view (x, z) of the paths, one colour per intervention, in one PNG.
void plot_trajectories(const std::vector<Trajectory>& runs, const std::string& png);

}  // namespace lit::sim
