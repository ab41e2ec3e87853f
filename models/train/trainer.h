// trainer.h - runs a variant's stages: data, optimiser, schedule, checkpoints, resume (docs/training.md).
#pragma once

#include "dataset.h"
#include "model.h"
#include "report.h"
#include "train_config.h"

#include <nlohmann/json.hpp>

#include <functional>
#include <string>
#include <vector>

namespace lit::train {

struct TrainOptions {
    std::vector<std::string> data_files;
    std::string out_dir;
    std::string device = "cpu";
    int threads = 0;          // 0: one per core
    bool resume = false;      // continue from out_dir/resume
    int64_t stop_after = -1;  // stop after this global step as if interrupted (resume state written); -1: never
    bool progress = true;     // the progress bar on stderr
    // a Chrome trace (chrome://tracing, Perfetto) of every LibTorch op of profile_steps steps of the first stage
    // run, after its first 3 (they warm up); empty: no profiling
    std::string profile_path;
    int profile_steps = 5;
    // data parallelism (distributed.h): this process is `rank` of `world_size`, meeting at master "host:port".
    // Each rank computes batch_size / world_size of every step's batch; rank 0 writes every file.
    int world_size = 1, rank = 0;
    std::string master = "127.0.0.1:29500";
    // called when a stage starts fresh (not when resumed), after its initialisation; tests watch the trainer here
    std::function<void(const StageSpec&, TorchPolicy&)> on_stage_start;
};

// timing of one stage, for docs/performance.md
struct StageTiming {
    std::string stage;
    int64_t steps = 0;
    double seconds_per_step = 0, samples_per_s = 0;  // samples = observations; x flow_samples_per_obs chunks
};

struct TrainResult {
    std::vector<std::string> stage_checkpoints;  // out_dir/<stage>.safetensors, in stage order
    std::string final_checkpoint;                // out_dir/model.safetensors (the last stage), empty if stopped
    std::vector<LogRow> log;
    std::vector<StageTiming> timing;
    bool stopped = false;  // interrupted (stop_after or request_stop) before the end
    int64_t skipped_steps = 0;  // updates skipped for a non-finite loss or gradient (logged as warnings)
};

// a checkpoint's metadata entry parsed as JSON, and its vocabulary; Error naming the file and key when missing.
nlohmann::json metadata_json(const Checkpoint& ck, const std::string& key);
std::vector<std::string> checkpoint_vocabulary(const Checkpoint& ck);

// the model of stage k: fresh DiT-style initialisation from the run's seed, every tensor from init (stage 0) or
// the backbone from backbone_init if given, then the backbone and expert carried over from the previous stage
// (the paper's Stage 2 start).
TorchPolicy build_stage_model(const TrainConfig& cfg, int stage, int vocab_size, TorchPolicy* previous);

// AdamW groups of the config's betas: matrices decayed by weight_decay, vectors (biases, norms) not decayed.
std::vector<torch::optim::OptimizerParamGroup> adamw_groups(const std::vector<torch::Tensor>& params, const TrainConfig& cfg);

// peak lr * linear warm-up, then cosine decay to min_lr_ratio * lr over the stage.
double learning_rate(const TrainConfig& cfg, int64_t step, int64_t stage_steps);

TrainResult run_training(const TrainConfig& cfg, const TrainOptions& options);

// asks a running run_training() to write its resume state and return (e.g. from a SIGINT handler).
void request_stop();
// whether request_stop() was called (other loops, e.g. pretraining, honour it too); and forgetting it.
bool stop_is_requested();
void clear_stop_request();

// LibTorch backend choices run_training() makes (oneDNN off: its convolution backward is wrong on some hosts).
void configure_torch_backend();

}  // namespace lit::train
