// dataset.h - LIBERO-style HDF5 demonstrations, decoded once into memory, and the batches the trainer draws
// from them (batch.h).
#pragma once

#include "batch.h"
#include "train_config.h"

#include <torch/torch.h>

#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace lit::train {

// one demonstration in memory.
struct Demo {
    int task = 0;                 // index into Dataset::instructions
    int length = 0;               // T
    std::vector<float> states;    // (T, S) raw
    std::vector<float> actions;   // (T, A) raw
    std::vector<uint8_t> images;  // (T, n_cam P, patch_dim) pixels in patch order; empty if not loaded
};

class Dataset {
public:
    // reads every data/demo_* of every file (one file per task). With load_images false the cameras are
    // not decoded at all. Throws Error naming the file, the demo and the key for a malformed dataset.
    static Dataset load(const std::vector<std::string>& files, const DataOptions& options, const ModelConfig& model,
                        bool load_images);

    // vocabulary of the instructions: "<unk>" then the sorted words.
    std::vector<std::string> build_vocabulary() const;
    // z-score statistics of every step's state and action (std floored at 1e-4, docs/model.md).
    Normalization compute_statistics() const;
    // token ids of each task's instruction under a vocabulary; call before batch().
    void set_vocabulary(const std::vector<std::string>& vocabulary);

    // samples are (demo, t) pairs over every step of every demo.
    int64_t size() const { return int64_t(index_.size()); }
    Batch batch(std::span<const int64_t> samples, const Normalization& norm, bool with_images) const;

    const std::vector<std::string>& instructions() const { return instructions_; }
    const std::vector<Demo>& demos() const { return demos_; }
    bool has_images() const { return has_images_; }

private:
    ModelConfig model_;
    std::vector<std::string> instructions_;
    std::vector<std::vector<int64_t>> task_tokens_;
    std::vector<Demo> demos_;
    std::vector<std::pair<int, int>> index_;  // sample -> (demo, t)
    bool has_images_ = false;
};

// patch rows (B, n_cam P, p p 3) <-> images (B n_cam, 3, s, s), the engine's patch order.
torch::Tensor patch_rows_to_images(const torch::Tensor& patches, const ModelConfig& model);
torch::Tensor images_to_patch_rows(const torch::Tensor& images, const ModelConfig& model);
// training augmentation of a batch's patch rows in [-1, 1] (DataOptions: shift_pixels, color_jitter), each image
// with its own draw from rng; returns the patch rows unchanged when both are off.
torch::Tensor augment_patches(const torch::Tensor& patches, const ModelConfig& model, const DataOptions& options,
                              std::mt19937_64& rng);

// resizes one (h, w, 3) RGB8 image to image_size^2 with INTER_AREA as the engine does (optionally rotated
// 180 degrees first) and writes its pixels in the engine's patch order: (P, 3 patch_size^2).
void image_to_patch_pixels(const uint8_t* rgb, int height, int width, const ModelConfig& model, bool flip,
                           uint8_t* out);

}  // namespace lit::train
