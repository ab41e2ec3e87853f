// collect.h - demonstrations: the scripted expert on fresh layouts, kept when they succeed, written by a
// DatasetWriter (dataset.h), optionally with slips and with a policy driving the start of each attempt.
//
//   DatasetWriter w(path, task, env_args);
//   int attempts = collect_demos(env, task, /*demos=*/50, /*seed=*/0, w);
#pragma once

#include "dataset.h"
#include "env.h"
#include "planner.h"
#include "tasks.h"

namespace lit::sim {

// runs the scripted expert on fresh layouts until `demos` succeed (at most 3x as many attempts) and writes
// them; returns the number of attempts. Demonstration i of attempt k uses layout seed seed * 1000003 + k.
// With probability slip_prob, the object under the gripper slips 3-4 cm away as the gripper starts closing:
// the expert closes on nothing, opens, retreats and grasps again, so the data shows how to recover from a
// missed grasp (the expert itself never misses; a policy does). The labels stay the expert's own actions.
//
// With a takeover driver, e.g. a policy (DAgger's idea with the expert as the teacher): it drives each attempt for a
// drawn number of steps (a multiple of `exec`, uniform in [0, horizon * max_steps]), then the expert takes over
// from wherever the episode is (ExpertPlanner::take_over) and only its steps are recorded. The data then holds
// the states the policy itself reaches (a wrong object approached, a drop in transit) with the expert's way out.
// Attempts the policy finishes before the switch, or that leave the expert fewer than `min_steps`, keep nothing.
struct Takeover {
    Planner* driver = nullptr;  // e.g. a PolicyPlanner; reset with every attempt
    int exec = 4;           // actions executed per driver chunk, as evaluations run it
    double horizon = 0.4;   // the switch step's range, as a fraction of the task's max_steps
    int min_steps = 8;      // a recorded segment shorter than one chunk teaches little
};
int collect_demos(Env& env, const Task& task, int demos, uint64_t seed, DatasetWriter& writer, double slip_prob = 0,
                  const Takeover* takeover = nullptr);

}  // namespace lit::sim
