// lit-infer: load a checkpoint, run one observation (image files + instruction + state), print the chunk.
#include "lit/observation_files.h"
#include "lit/policy.h"
#include "lit/threads.h"

#include "lit/cli.h"

#include <cstdio>
#include <iostream>

int main(int argc, char** argv) {
    CLI::App app{"lit-infer: run a LIT checkpoint on one observation"};
    std::string checkpoint, instruction, state_csv, goal_csv;
    std::vector<std::string> images;
    uint64_t seed = 0;
    std::string threads = "auto";
    app.add_option("--checkpoint", checkpoint, "safetensors checkpoint")->required();
    app.add_option("--image", images, "camera=path.png|jpg, once per camera")->required();
    app.add_option("--instruction", instruction, "language instruction")->required();
    app.add_option("--state", state_csv, "robot state, comma-separated")->required();
    app.add_option("--goal", goal_csv, "terminal pose g (stage1 checkpoints only), comma-separated");
    app.add_option("--seed", seed, "noise seed");
    app.add_option("--threads", threads, "engine threads: auto (the cores other processes leave free) or a count")
        ->capture_default_str();
    LIT_CLI_PARSE(app, argc, argv);

    try {
        lit::EngineThreads engine_threads(lit::parse_threads(threads, "--threads"));
        engine_threads.apply();
        std::cerr << engine_threads.describe() << "\n";
        auto policy = lit::Policy::load(checkpoint);
        std::vector<std::vector<uint8_t>> buffers;
        lit::Observation obs = lit::tools::observation_from_files(images, instruction, state_csv, seed, buffers);
        if (!goal_csv.empty()) obs.goal = lit::tools::parse_floats(goal_csv, "--goal");
        const lit::ActionChunk r = policy->infer(obs);
        if (!r.ok()) {
            std::cerr << "lit-infer: request refused: " << r.error << "\n";
            return 2;
        }
        if (!r.unknown_words.empty()) {
            std::cerr << "lit-infer: warning: instruction words not in the vocabulary, read as <unk>:";
            for (const auto& w : r.unknown_words) std::cerr << " '" << w << "'";
            std::cerr << "\n";
        }
        std::printf("action chunk (%d x %d), preprocess %.2f ms, inference %.2f ms\n", r.horizon, r.action_dim,
                    r.preprocess_ms, r.inference_ms);
        for (int h = 0; h < r.horizon; ++h) {
            std::printf("  a[%d] =", h);
            for (int a = 0; a < r.action_dim; ++a) std::printf(" %+.4f", r.actions[h * r.action_dim + a]);
            std::printf("\n");
        }
        if (!r.goal_pose.empty()) {
            std::printf("  g_hat =");
            for (float g : r.goal_pose) std::printf(" %+.4f", g);
            std::printf("\n");
        }
    } catch (const std::exception& e) {
        std::cerr << "lit-infer: " << e.what() << "\n";
        return 1;
    }
    return 0;
}
