// lit-infer: load a checkpoint, run one observation (image files + instruction + state), print the chunk;
// --attention out.png also writes where the expert looks (Policy::attention, docs/model.md).
#include "lit/observation_files.h"
#include "lit/policy.h"
#include "lit/threads.h"

#include "lit/cli.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>
#include <iostream>

namespace {

// each camera's image (side x side) under its patch grid's weights, cameras left to right in the config's
// order; one colour scale for all of them, the largest weight red.
cv::Mat attention_image(const lit::ModelConfig& c, const lit::Observation& obs, const lit::AttentionReadout& r, int side) {
    const int grid = c.image_size / c.patch_size, P = grid * grid;
    const float top = *std::max_element(r.visual.begin(), r.visual.end());
    std::vector<cv::Mat> panels;
    for (size_t cam = 0; cam < c.cameras.size(); ++cam) {
        const auto img = std::find_if(obs.images.begin(), obs.images.end(), [&](const auto& i) { return i.camera == c.cameras[cam]; });
        cv::Mat bgr;
        if (img->encoding == lit::ImageEncoding::raw_rgb8)
            cv::cvtColor(cv::Mat(img->height, img->width, CV_8UC3, const_cast<uint8_t*>(img->bytes.data())), bgr, cv::COLOR_RGB2BGR);
        else
            bgr = cv::imdecode(cv::Mat(1, int(img->bytes.size()), CV_8U, const_cast<uint8_t*>(img->bytes.data())), cv::IMREAD_COLOR);
        cv::resize(bgr, bgr, {side, side}, 0, 0, cv::INTER_AREA);
        cv::Mat weights(grid, grid, CV_32F, const_cast<float*>(r.visual.data() + cam * P)), heat;
        weights.convertTo(heat, CV_8U, 255.0 / std::max(top, 1e-12f));
        cv::resize(heat, heat, {side, side}, 0, 0, cv::INTER_NEAREST);  // one block per visual token
        cv::applyColorMap(heat, heat, cv::COLORMAP_JET);
        cv::addWeighted(bgr, 0.5, heat, 0.5, 0, bgr);
        cv::putText(bgr, c.cameras[cam], {6, 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1, cv::LINE_AA);
        panels.push_back(bgr);
    }
    cv::Mat out;
    cv::hconcat(panels, out);
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"lit-infer: run a LIT checkpoint on one observation"};
    std::string checkpoint, instruction, state_csv, goal_csv;
    std::vector<std::string> images;
    uint64_t seed = 0;
    std::string threads = "auto", attention_png;
    app.add_option("--checkpoint", checkpoint, "safetensors checkpoint")->required();
    app.add_option("--image", images, "camera=path.png|jpg, once per camera")->required();
    app.add_option("--instruction", instruction, "language instruction")->required();
    app.add_option("--state", state_csv, "robot state, comma-separated")->required();
    app.add_option("--goal", goal_csv, "terminal pose g (stage1 checkpoints only), comma-separated");
    app.add_option("--seed", seed, "noise seed");
    app.add_option("--attention", attention_png,
                   "also write where the expert looks as a heatmap over the cameras (PNG; models that read images)");
    app.add_option("--threads", threads, "engine threads: auto (the cores other processes leave free) or a count")
        ->capture_default_str();
    std::string precision = "fp32";
    app.add_option("--precision", precision, "matrix products: fp32, or bf16 operands with fp32 accumulation")
        ->capture_default_str();
    LIT_CLI_PARSE(app, argc, argv);

    try {
        lit::EngineThreads engine_threads(lit::parse_threads(threads, "--threads"));
        engine_threads.apply();
        std::cerr << engine_threads.describe() << "\n";
        auto policy = lit::Policy::load(checkpoint, {}, lit::CheckpointStorage::mapped, lit::parse_precision(precision));
        std::vector<std::vector<uint8_t>> buffers;
        lit::Observation obs = lit::tools::observation_from_files(images, instruction, state_csv, seed, buffers);
        if (!goal_csv.empty()) obs.goal = lit::tools::parse_floats(goal_csv, "--goal");
        lit::AttentionReadout readout;
        if (!attention_png.empty()) {
            const std::string refused = policy->check(obs);
            if (!refused.empty()) {
                std::cerr << "lit-infer: request refused: " << refused << "\n";
                return 2;
            }
            readout = policy->attention(obs);
        }
        const lit::ActionChunk r = attention_png.empty() ? policy->infer(obs) : readout.chunk;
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
        if (!attention_png.empty()) {
            if (!cv::imwrite(attention_png, attention_image(policy->config(), obs, readout, 256)))
                throw lit::Error("cannot write " + attention_png);
            std::printf("attention: %.1f%% of the action tokens' attention reaches the image; heatmap in %s\n",
                        100.0 * readout.visual_mass, attention_png.c_str());
        }
    } catch (const std::exception& e) {
        std::cerr << "lit-infer: " << e.what() << "\n";
        return 1;
    }
    return 0;
}
