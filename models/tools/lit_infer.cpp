// lit-infer: load a checkpoint, run one observation (image files + instruction + state), print the chunk.
#include "lit/policy.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

namespace {

std::vector<float> parse_floats(const std::string& csv) {
    std::vector<float> v;
    std::stringstream ss(csv);
    for (std::string item; std::getline(ss, item, ',');) v.push_back(std::stof(item));
    return v;
}

std::vector<uint8_t> read_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw lit::Error("cannot read " + path);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

lit::ImageEncoding encoding_of(const std::string& path) {
    const auto dot = path.rfind('.');
    const std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
    if (ext == "png" || ext == "PNG") return lit::ImageEncoding::png;
    if (ext == "jpg" || ext == "jpeg" || ext == "JPG" || ext == "JPEG") return lit::ImageEncoding::jpeg;
    throw lit::Error(path + ": expected a .png, .jpg or .jpeg file");
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"lit-infer: run a LIT checkpoint on one observation"};
    std::string checkpoint, instruction, state_csv, goal_csv;
    std::vector<std::string> images;
    uint64_t seed = 0;
    app.add_option("--checkpoint", checkpoint, "safetensors checkpoint")->required();
    app.add_option("--image", images, "camera=path.png|jpg, once per camera")->required();
    app.add_option("--instruction", instruction, "language instruction")->required();
    app.add_option("--state", state_csv, "robot state, comma-separated")->required();
    app.add_option("--goal", goal_csv, "terminal pose g (stage1 checkpoints only), comma-separated");
    app.add_option("--seed", seed, "noise seed");
    CLI11_PARSE(app, argc, argv);

    try {
        auto policy = lit::Policy::load(checkpoint);
        std::vector<std::vector<uint8_t>> buffers;
        lit::Observation obs;
        obs.instruction = instruction;
        obs.state = parse_floats(state_csv);
        obs.seed = seed;
        if (!goal_csv.empty()) obs.goal = parse_floats(goal_csv);
        buffers.reserve(images.size());
        for (const auto& spec : images) {
            const auto eq = spec.find('=');
            if (eq == std::string::npos) throw lit::Error("--image expects camera=path, got '" + spec + "'");
            const std::string path = spec.substr(eq + 1);
            buffers.push_back(read_file(path));
            obs.images.push_back({spec.substr(0, eq), encoding_of(path), 0, 0, buffers.back()});
        }
        const lit::ActionChunk r = policy->infer(obs);
        if (!r.ok()) {
            std::cerr << "lit-infer: request refused: " << r.error << "\n";
            return 2;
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
