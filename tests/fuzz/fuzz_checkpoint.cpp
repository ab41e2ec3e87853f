// fuzz_checkpoint: arbitrary bytes as a checkpoint file must load or be refused with lit::Error, nothing else.
#include "lit/policy.h"

#include <unistd.h>

#include <cstdio>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string path = "/tmp/fuzz_checkpoint_" + std::to_string(::getpid()) + ".safetensors";
    if (FILE* f = std::fopen(path.c_str(), "wb")) {
        std::fwrite(data, 1, size, f);
        std::fclose(f);
    }
    try {
        auto policy = lit::Policy::load(path);
        // a checkpoint that loads must also answer (or refuse) an observation without crashing
        lit::Observation obs;
        obs.instruction = "pick up the cube";
        obs.state.assign(policy->config().state_dim, 0.0f);
        obs.goal = obs.state;
        static const std::vector<uint8_t> pixels(16 * 16 * 3, 100);
        for (const auto& cam : policy->config().cameras)
            obs.images.push_back({cam, lit::ImageEncoding::raw_rgb8, 16, 16, pixels});
        if (policy->config().d_model <= 256 && policy->config().n_layers <= 4) policy->infer(obs);
    } catch (const lit::Error&) {
    }
    return 0;
}
