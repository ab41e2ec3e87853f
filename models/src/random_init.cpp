// random_init.cpp - randomly initialised checkpoints, for tests and benchmarks before trained models exist.
#include "lit/policy.h"

#include "lit/noise.h"

#include <cmath>

namespace lit {

void write_random_checkpoint(const std::string& path, ModelConfig config, const std::vector<std::string>& vocabulary,
                             uint64_t seed) {
    config.vocab_size = int(vocabulary.size());
    config.validate();
    const auto specs = expected_tensors(config);
    std::vector<std::vector<float>> values(specs.size());
    std::vector<TensorData> tensors;
    for (size_t i = 0; i < specs.size(); ++i) {
        const auto& s = specs[i];
        size_t n = 1;
        for (auto d : s.shape) n *= size_t(d);
        values[i].resize(n);
        gaussian_noise(seed * 1000003u + i, values[i].data(), n);
        const bool is_bias = s.name.ends_with(".bias");
        const bool is_matrix = s.shape.size() >= 2 && s.name.ends_with(".weight");  // linear or conv kernel
        int64_t fan_in = 1;
        for (size_t k = 1; k < s.shape.size(); ++k) fan_in *= s.shape[k];
        const bool is_norm_gain = s.shape.size() == 1 && s.name.ends_with(".weight");
        // every tensor is non-trivial (adaLN gates too) so tests exercise every path; the trainer zero-inits gates.
        for (float& v : values[i]) {
            if (is_matrix) v /= std::sqrt(float(fan_in));
            else if (is_norm_gain) v = 1.0f + 0.1f * v;
            else if (is_bias) v *= 0.02f;
            else v *= 0.5f;  // embeddings and latents
        }
        tensors.push_back({s.name, s.shape, values[i]});
    }
    Normalization norm;
    norm.state_mean.assign(config.state_dim, 0.0f);
    norm.state_std.assign(config.state_dim, 1.0f);
    norm.action_mean.assign(config.action_dim, 0.0f);
    norm.action_std.assign(config.action_dim, 1.0f);
    write_checkpoint(path, tensors,
                     policy_metadata(config, norm, vocabulary, {{"variant", "random"}, {"seed", std::to_string(seed)}}));
}

}  // namespace lit
