// batch.h - what one optimisation step reads: a batch of samples in model units, as tensors.
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace lit::train {

// a batch in model units: everything normalised, images as patch rows in [-1, 1].
struct Batch {
    torch::Tensor tokens;      // (B, T) int64, padded with 0 past each instruction
    torch::Tensor lang_mask;   // (B, T) bool, true for real tokens
    torch::Tensor state;       // (B, S)
    torch::Tensor patches;     // (B, n_cam P, patch_dim); undefined for image-free batches
    torch::Tensor actions;     // (B, H, A) target chunk a_t .. a_{t+H-1} (repeats the last action past the end)
    torch::Tensor goal;        // (B, S) g_t = state at t + H, clamped to the episode's last step
    torch::Tensor goal_valid;  // (B) 1 where t + H lies inside the episode, 0 where the goal was clamped

    Batch to(const torch::Device& device) const;
    // rows [begin, end) of every tensor: one rank's shard of a global batch
    Batch rows(int64_t begin, int64_t end) const;
};

}  // namespace lit::train
