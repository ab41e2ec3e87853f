// train_config.h - a training run: variant, stage sequence, optimiser and data options (configs/train/*.yaml).
#pragma once

#include "lit/config.h"

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace lit::train {

// one stage of a variant: the model it trains and how.
struct StageSpec {
    std::string name;                   // "stage1", "stage2", or "train" for single-stage variants
    Conditioning conditioning = Conditioning::baseline;
    PoseDecoder pose_decoder = PoseDecoder::none;
    double fraction = 1.0;              // share of the run's optimisation steps
    bool freeze_backbone = false;       // image-free stages keep the backbone frozen (paper, Stage 1)
    // the stage's first steps keep the expert as the stage found it (Stage 2: the Stage-1 prior) while the rest
    // trains, so the interface learns to condition that expert before the expert adapts to it (the switch
    // ablation, issue 36; the paper leaves the switch open)
    int64_t freeze_expert_steps = 0;
};

// where the policy's inputs sit in a LIBERO-style HDF5 demo (data/demo_i/...).
struct DataOptions {
    std::map<std::string, std::string> camera_keys = {{"agentview", "agentview_rgb"}, {"wrist", "eye_in_hand_rgb"}};
    std::vector<std::string> state_keys = {"ee_pos", "ee_ori", "gripper_states"};  // concatenated, under obs/
    std::string action_key = "actions";
    bool flip_images = false;  // LIBERO renders upside-down: rotate 180 degrees at load
    // training-time image augmentation, per image of every sample (drawn from the step's seed):
    int shift_pixels = 0;       // DrQ random shift: pad this many pixels (edge-replicated), crop back at random
    double color_jitter = 0.0;  // brightness and contrast each scaled by 1 + U(-j, j)
};

struct TrainConfig {
    std::string variant;
    ModelConfig model;  // sizes; conditioning and pose_decoder are set per stage
    std::vector<StageSpec> stages;
    DataOptions data;

    int64_t steps = 30000;  // optimisation steps of the whole run, all stages together
    int batch_size = 32;    // observations per step
    int flow_samples_per_obs = 4;  // (tau, eps) draws per observation sharing one encoded conditioning
    double lr = 3e-4;
    double weight_decay = 0.01;
    double beta1 = 0.9, beta2 = 0.95;
    int64_t warmup_steps = 500;  // per stage, linear warm-up then cosine decay
    double min_lr_ratio = 0.1;   // cosine floor as a fraction of lr
    double grad_clip = 1.0;      // max global gradient norm
    double pose_weight = 0.3;    // lambda_pose
    uint64_t seed = 0;
    int log_every = 10;
    int64_t checkpoint_every = 1000;
    std::string backbone_init;  // optional safetensors file whose backbone.* tensors initialise the backbone
    // optional policy checkpoint that initialises every tensor of the first stage's model (fine-tuning, or
    // continuing a finished run); its vocabulary and normalisation are kept, so the policy's inputs mean the same
    std::string init;
    // the layers' products: fp32, or bf16 operands with fp32 accumulation, weights and optimiser (precision.h)
    Precision precision = Precision::fp32;

    // the model a stage trains: sizes from `model`, conditioning and pose decoder from the stage.
    ModelConfig stage_model(const StageSpec& s) const;
    // optimisation steps of each stage; they sum to `steps`.
    std::vector<int64_t> stage_steps() const;
    void validate() const;
};

// reads a training yaml; `model` may be a path to a model yaml (relative to the repository root or to this file)
// or a map of model keys, or both (`model_config` path, then `model` overrides). Throws Error naming the problem.
TrainConfig train_config_from_yaml_file(const std::string& path);

}  // namespace lit::train
