// lit/policy.h - load a LIT checkpoint and turn observations into action chunks.
//
//   auto policy = lit::Policy::load("models/default.safetensors");
//   lit::Observation obs{...};
//   lit::ActionChunk chunk = policy->infer(obs);          // or infer(batch) for B observations in one pass
#pragma once

#include "lit/checkpoint.h"
#include "lit/config.h"

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lit {

enum class ImageEncoding { raw_rgb8, jpeg, png };

// one camera's image; bytes are borrowed from the caller for the duration of infer().
struct CameraImage {
    std::string camera;
    ImageEncoding encoding = ImageEncoding::raw_rgb8;
    int width = 0, height = 0;  // required for raw_rgb8; for jpeg/png 0 means "any", else must match
    std::span<const uint8_t> bytes;
};

struct Observation {
    std::vector<CameraImage> images;  // exactly the config's cameras, any order
    std::string instruction;
    std::vector<float> state;               // state_dim values, un-normalised
    std::optional<std::vector<float>> goal;  // terminal pose g, only for conditioning = stage1
    uint64_t seed = 0;                       // noise seed; the same seed gives the same chunk
};

enum class Status { ok, invalid_argument, internal };

struct ActionChunk {
    Status status = Status::ok;
    std::string error;          // names the problem when status != ok
    int horizon = 0, action_dim = 0;
    std::vector<float> actions;  // (horizon, action_dim) row-major, un-normalised
    std::vector<float> goal_pose;  // predicted terminal pose g_hat (state_dim), empty without a pose decoder
    std::vector<std::string> unknown_words;  // instruction words not in the vocabulary, read as <unk>
    double preprocess_ms = 0, inference_ms = 0;  // inference_ms is the whole batch's forward pass
    bool ok() const { return status == Status::ok; }
};

class Policy {
public:
    // maps and validates the checkpoint; throws Error naming the problem.
    static std::shared_ptr<const Policy> load(const std::string& path, const CheckpointLimits& limits = {},
                                              CheckpointStorage storage = CheckpointStorage::mapped);
    ~Policy();

    // runs B observations in one batched pass. A bad observation gets its own error result and does not
    // affect the others. Thread-safe: concurrent calls use separate scratch buffers.
    std::vector<ActionChunk> infer(std::span<const Observation> batch) const;
    ActionChunk infer(const Observation& obs) const;

    // checks one observation without running the model; returns the error message or empty.
    std::string check(const Observation& obs) const;

    const ModelConfig& config() const;
    const Normalization& normalization() const;
    const std::vector<std::string>& vocabulary() const;
    const Checkpoint& checkpoint() const;
    // multiply-add FLOPs (2 per MAC) of one request with an instruction of n_lang_tokens tokens.
    double flops_per_request(int n_lang_tokens) const;

    struct Impl;

private:
    explicit Policy(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
};

// writes a randomly initialised checkpoint for any config (tests and benchmarks before trained models exist).
void write_random_checkpoint(const std::string& path, ModelConfig config, const std::vector<std::string>& vocabulary,
                             uint64_t seed);

}  // namespace lit
