// lit/policy.h - load a LIT checkpoint and turn observations into action chunks.
//
//   auto policy = lit::Policy::load("models/default.safetensors");
//   lit::Observation obs{...};
//   lit::ActionChunk chunk = policy->infer(obs);          // or infer(batch) for B observations in one pass
#pragma once

#include "lit/checkpoint.h"
#include "lit/config.h"
#include "lit/observation.h"

#include <memory>
#include <span>
#include <string>
#include <vector>

namespace lit {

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
