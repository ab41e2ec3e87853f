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

}  // namespace lit::sim
