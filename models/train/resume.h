// resume.h - a run's resume state in out_dir/resume: where it stopped (state.json), the model and the optimiser
// there, so that `lit-train train --resume` continues it step for step (docs/training.md, "Long runs").
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <string>

namespace lit::train {

struct ResumePoint {
    int stage = 0;            // the stage to continue
    int64_t stage_step = 0;   // its steps already done; 0: it starts from the previous stage's checkpoint
    int64_t step = 0;         // global steps done
};

// dir/state.json; throws Error when there is none or it was written by a run of another variant.
ResumePoint read_resume_point(const std::filesystem::path& dir, const std::string& variant);
// writes dir/state.json through a rename, after what it refers to: a state on disk is always whole.
void write_resume_point(const std::filesystem::path& dir, const std::string& variant, const ResumePoint& point);

// the model at the resume point (lit-train writes it with save_policy)
std::filesystem::path resume_model_path(const std::filesystem::path& dir);
// the optimiser's moments at the resume point, written through a rename too
void save_optimizer(const std::filesystem::path& dir, torch::optim::Optimizer& optimizer);
void load_optimizer(const std::filesystem::path& dir, torch::optim::Optimizer& optimizer);

}  // namespace lit::train
