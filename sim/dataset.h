// dataset.h - demonstrations written in LIBERO's HDF5 layout (robomimic style), one file per task.
//
//   DatasetWriter w("out/goal_red_cube_plate_demo.hdf5", task, env_args);
//   w.add(demo);   // data/demo_0, data/demo_1, ...
//   w.close();     // writes the `data` attributes: problem_info, env_args, num_demos, total
//
// Images are stored upright (top row first), unlike LIBERO's upside-down OpenGL frames; the `data` group's
// attribute `image_convention` says so.
#pragma once

#include "env.h"
#include "planner.h"
#include "tasks.h"

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace lit::sim {

struct Demo {
    std::vector<Obs> obs;
    std::vector<Action> actions;
    std::vector<std::vector<float>> states;        // MuJoCo qpos + qvel
    std::vector<std::array<float, 9>> robot_states;  // palm pos + quat + fingers
    void clear() { *this = {}; }
};

class DatasetWriter {
public:
    DatasetWriter(const std::string& path, const Task& task, const nlohmann::json& env_args);
    ~DatasetWriter();
    void add(const Demo& demo);
    void close();
    int demos() const { return n_demos_; }
    long steps() const { return total_; }

private:
    struct File;
    std::unique_ptr<File> f_;
    const Task& task_;
    nlohmann::json env_args_;
    int n_demos_ = 0;
    long total_ = 0;
};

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
