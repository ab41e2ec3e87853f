// probe.h - where a trained policy's action error lies, per action dimension and chunk step, on fixed draws
// (docs/training.md, "Probing a checkpoint"; the Stage-1 diagnosis of issue 36).
//
//   TorchPolicy p = load_torch_policy("runs/lit_s0/stage1.safetensors");
//   ProbeResult r = probe_policy(p, data, norm, {.samples = 2048});
//   // r.flow_loss[a]: the flow-matching loss E||v - (A - eps)||^2 of dimension a, the quantity the trainer
//   // minimises; r.chunk_mse[a]: the squared error of the chunk sampled with N Euler steps, what a robot sees.
//
// Every draw (which samples, tau, eps, the sampler's noise) comes from the seed, so two checkpoints probed with
// the same options are scored on the same draws and their rows compare directly. Units are the model's
// (z-scored actions).
#pragma once

#include "dataset.h"
#include "model.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace lit::train {

// a policy checkpoint (any stage of any variant, goal encoder included) as a LibTorch model; its vocabulary and
// normalisation come with it.
struct LoadedPolicy {
    TorchPolicy policy{nullptr};
    std::vector<std::string> vocabulary;
    Normalization norm;
};
LoadedPolicy load_torch_policy(const std::string& checkpoint);

// what replaces g for a goal-conditioned (Stage-1) policy: the chunk's own terminal pose, or the mean state
// (zero in normalised units), which shows how much of the fit g carries.
enum class ProbeGoal { given, withheld };

struct ProbeOptions {
    int64_t samples = 2048;
    uint64_t seed = 0;
    int flow_samples = 4;  // (tau, eps) pairs per sample for the flow loss
    ProbeGoal goal = ProbeGoal::given;
    int64_t batch = 256;   // samples per forward pass (memory only; results do not depend on it)
};

struct ProbeResult {
    int64_t samples = 0;
    std::vector<double> flow_loss;        // (A) per action dimension
    std::vector<double> chunk_mse;        // (A) per action dimension, sampled chunk vs the demonstration's
    std::vector<double> chunk_mse_step;   // (H) per chunk step, over dimensions
    // the flow loss in four bands of tau, [0, .25) .. [.75, 1]: near tau = 1 (data) the target velocity
    // (A - A_tau) / (1 - tau) magnifies any error in the chunk by 1 / (1 - tau), so a uniform tau's loss has a
    // floor set by that band even when the sampled chunk is nearly exact (docs/training.md)
    std::vector<double> flow_loss_by_tau;
    double flow_loss_mean = 0, chunk_mse_mean = 0;
    nlohmann::json to_json() const;
};

ProbeResult probe_policy(TorchPolicy& policy, const Dataset& data, const Normalization& norm, const ProbeOptions& options);

}  // namespace lit::train
