// synthetic.h - small LIBERO-layout HDF5 files for tests and smoke runs.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace lit::train {

// a reaching task: the end effector moves towards a target drawn in both cameras, so images carry the
// information the actions need. With two targets (a red and a green square at independent places, both at
// height 0) it reaches the one `reach` names: the right action then needs the image for where and the
// instruction for which. Faults can be injected to exercise the dataset's errors.
struct SyntheticSpec {
    std::string instruction = "pick up the red cube";
    int demos = 4;
    int steps = 24;        // T per demo
    int image_size = 32;   // stored side (the trainer resizes to the model's image_size)
    uint64_t seed = 0;
    bool two_targets = false;
    int reach = 0;              // with two_targets: 0 reaches the red square, 1 the green one
    bool blank_images = false;  // every pixel the same: an image-blind control
    std::vector<std::string> omit;  // keys not to write: "problem_info", "obs/ee_pos", "obs/agentview_rgb", "actions", ...
    std::string widen;     // a key written with one column (channel for images) too many
    int empty_demo = -1;   // this demo is written with 0 steps
};

void write_synthetic_libero(const std::string& path, const SyntheticSpec& spec);

}  // namespace lit::train
