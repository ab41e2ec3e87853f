// test_train.cpp - the LibTorch trainer: data, stages, ablation architectures, resume, and parity with the engine.
#include "dataset.h"
#include "distributed.h"
#include "model.h"
#include "precision.h"
#include "probe.h"
#include "synthetic.h"
#include "trainer.h"

#include "lit/bf16.h"
#include "lit/policy.h"
#include "lit/noise.h"
#include "lit/tokenizer.h"

#include <H5Cpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <set>
#include <tuple>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace lit;
using namespace lit::train;

namespace {

struct TempDir {
    fs::path path;
    TempDir() {
        static int counter = 0;
        path = fs::temp_directory_path() / ("lit_train_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
        fs::create_directories(path);
    }
    ~TempDir() { fs::remove_all(path); }
    std::string operator/(const std::string& name) const { return (path / name).string(); }
};

ModelConfig tiny() { return config_from_yaml_file("configs/models/tiny.yaml"); }

// a variant's config with tiny sizes and a budget of a few steps
TrainConfig tiny_variant(const std::string& variant, int64_t steps = 6) {
    TrainConfig cfg = train_config_from_yaml_file("configs/train/" + variant + ".yaml");
    cfg.model = tiny();
    cfg.steps = steps, cfg.batch_size = 8, cfg.flow_samples_per_obs = 2, cfg.warmup_steps = 2, cfg.log_every = 1;
    cfg.checkpoint_every = 1000;
    return cfg;
}

// two tasks with instructions of different lengths (so batches are padded)
std::vector<std::string> two_tasks(const TempDir& dir, std::vector<std::string> omit = {}) {
    SyntheticSpec a, b;
    a.demos = b.demos = 3, a.steps = b.steps = 12, a.image_size = b.image_size = 24;
    a.instruction = "pick up the red cube", b.instruction = "put the bowl on the plate next to the stove";
    a.seed = 1, b.seed = 2, a.omit = b.omit = omit;
    write_synthetic_libero(dir / "a.hdf5", a);
    write_synthetic_libero(dir / "b.hdf5", b);
    return {dir / "a.hdf5", dir / "b.hdf5"};
}

TrainOptions quiet(const std::vector<std::string>& files, const std::string& out) {
    TrainOptions o;
    o.data_files = files, o.out_dir = out, o.threads = 1, o.progress = false;
    return o;
}

std::map<std::string, torch::Tensor> snapshot(TorchPolicy& p, const std::string& prefix) {
    std::map<std::string, torch::Tensor> out;
    for (auto& [name, t] : named_tensors(p))
        if (name.rfind(prefix, 0) == 0) out[name] = t.detach().clone();
    return out;
}

torch::Tensor from_view(const TensorView& v) {
    return torch::from_blob(const_cast<float*>(v.data), v.shape, torch::kFloat32).clone();
}

// non-trivial values for every tensor (the trainer's init zeroes the adaLN gates, which would hide paths)
void randomise(TorchPolicy& p, uint64_t seed) {
    torch::NoGradGuard g;
    torch::manual_seed(seed);
    for (auto& [name, t] : named_tensors(p)) {
        if (t.dim() >= 2) t.normal_(0.0, 1.0 / std::sqrt(double(t[0].numel())));  // linear or conv kernel
        else if (name.find(".ln") != std::string::npos && name.ends_with(".weight")) t.normal_(1.0, 0.1);
        else t.normal_(0.0, 0.1);
    }
}

}  // namespace

TEST(TrainData, ReadsLiberoLayoutWithGoalsAndStatistics) {
    TempDir dir;
    const auto files = two_tasks(dir);
    const ModelConfig m = tiny();
    Dataset d = Dataset::load(files, DataOptions{}, m, true);
    ASSERT_EQ(d.instructions().size(), 2u);
    EXPECT_EQ(d.instructions()[1], "put the bowl on the plate next to the stove");
    EXPECT_EQ(d.demos().size(), 6u);
    EXPECT_EQ(d.size(), 6 * 12);
    const auto vocab = d.build_vocabulary();
    EXPECT_EQ(vocab[0], "<unk>");
    EXPECT_TRUE(std::count(vocab.begin(), vocab.end(), "stove") == 1 && std::count(vocab.begin(), vocab.end(), "the") == 1);

    const Normalization n = d.compute_statistics();
    double mean0 = 0;
    for (const auto& demo : d.demos())
        for (int t = 0; t < demo.length; ++t) mean0 += demo.states[size_t(t) * 8];
    EXPECT_NEAR(n.state_mean[0], mean0 / 72, 1e-5);
    EXPECT_FLOAT_EQ(n.action_std[4], 1e-4f);  // a constant action dimension is floored, not zero

    d.set_vocabulary(vocab);
    const int H = m.horizon, T = 12;
    const int64_t first = 0, last = T - 1, near_end = T - 3, other_task = 3 * T;
    const std::vector<int64_t> idx = {first, last, near_end, other_task};
    const Batch b = d.batch(idx, n, true);
    EXPECT_EQ(b.patches.sizes(), (std::vector<int64_t>{4, m.visual_tokens(), m.patch_dim()}));
    EXPECT_LE(b.patches.max().item<float>(), 1.0f);
    EXPECT_GE(b.patches.min().item<float>(), -1.0f);
    EXPECT_EQ(b.tokens.size(1), 10);  // the longer instruction; the shorter one is padded
    EXPECT_EQ(b.lang_mask[0].sum().item<int>(), 5);
    EXPECT_EQ(b.lang_mask[3].sum().item<int>(), 10);
    const Demo& demo0 = d.demos()[0];
    auto norm_state = [&](int t, int s) { return (demo0.states[size_t(t) * 8 + s] - n.state_mean[s]) / n.state_std[s]; };
    EXPECT_NEAR(b.goal[0][0].item<float>(), norm_state(H, 0), 1e-5);  // g_t = s_{t+H}
    EXPECT_EQ(b.goal_valid[0].item<float>(), 1.0f);
    EXPECT_NEAR(b.goal[1][0].item<float>(), norm_state(T - 1, 0), 1e-5);  // clamped at the episode end
    EXPECT_EQ(b.goal_valid[1].item<float>(), 0.0f);
    EXPECT_EQ(b.goal_valid[2].item<float>(), 0.0f);
    EXPECT_TRUE(torch::equal(b.actions[1][0], b.actions[1][H - 1]));  // the last action repeats past the end
}

TEST(TrainData, FlipRotatesImages180Degrees) {
    ModelConfig m = tiny();
    std::vector<uint8_t> img(16 * 16 * 3);
    for (size_t i = 0; i < img.size(); ++i) img[i] = uint8_t(i * 7 % 251);
    std::vector<uint8_t> plain(size_t(m.patches_per_camera()) * m.patch_dim()), flipped(plain.size());
    image_to_patch_pixels(img.data(), 16, 16, m, false, plain.data());
    image_to_patch_pixels(img.data(), 16, 16, m, true, flipped.data());
    // patch 0's first pixel is image pixel (0, 0); flipped it is pixel (15, 15)
    for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(plain[c], img[c]);
        EXPECT_EQ(flipped[c], img[(15 * 16 + 15) * 3 + c]);
    }
}

// one batch of tiny's two cameras, 16x16 each, from distinct pixel values: (patch rows, the images as (n, 3, s, s))
std::pair<torch::Tensor, torch::Tensor> two_camera_batch(const ModelConfig& m, int B) {
    const int s = m.image_size, n_cam = int(m.cameras.size()), P = m.patches_per_camera();
    torch::Tensor rows = torch::empty({B, n_cam * P, m.patch_dim()}), images = torch::empty({B * n_cam, 3, s, s});
    std::vector<uint8_t> img(size_t(s) * s * 3), px(size_t(P) * m.patch_dim());
    for (int b = 0; b < B; ++b)
        for (int cam = 0; cam < n_cam; ++cam) {
            for (size_t i = 0; i < img.size(); ++i) img[i] = uint8_t((i * 7 + b * 13 + cam * 61) % 251);
            image_to_patch_pixels(img.data(), s, s, m, false, px.data());
            rows[b].slice(0, cam * P, (cam + 1) * P) =
                torch::from_blob(px.data(), {P, m.patch_dim()}, torch::kUInt8).to(torch::kFloat32);
            // independent layout: pixel (y, x, channel) of an HWC image
            images[b * n_cam + cam] = torch::from_blob(img.data(), {s, s, 3}, torch::kUInt8).permute({2, 0, 1}).to(torch::kFloat32);
        }
    return {rows, images};
}

TEST(TrainData, PatchRowsAndImagesConvertExactly) {
    const ModelConfig m = tiny();
    const auto [rows, images] = two_camera_batch(m, 3);
    EXPECT_TRUE(torch::equal(patch_rows_to_images(rows, m), images));
    EXPECT_TRUE(torch::equal(images_to_patch_rows(images, m), rows));
}

TEST(TrainData, AugmentationShiftsEachImageWithinThePad) {
    ModelConfig m = tiny();
    const auto [rows, images] = two_camera_batch(m, 4);
    DataOptions off;
    std::mt19937_64 rng(5);
    EXPECT_TRUE(torch::equal(augment_patches(rows, m, off, rng), rows));  // nothing asked, nothing changed

    DataOptions shift;
    shift.shift_pixels = 2;
    const torch::Tensor out = patch_rows_to_images(augment_patches(rows, m, shift, rng), m);
    // every output image is the input shifted by some (dy, dx) in [-2, 2]^2 with edge pixels repeated
    const int s = m.image_size;
    int moved = 0;
    for (int64_t i = 0; i < out.size(0); ++i) {
        bool found = false;
        for (int dy = -2; dy <= 2 && !found; ++dy)
            for (int dx = -2; dx <= 2 && !found; ++dx) {
                const torch::Tensor ys = torch::arange(s).add(dy).clamp(0, s - 1), xs = torch::arange(s).add(dx).clamp(0, s - 1);
                const torch::Tensor want = images[i].index_select(1, ys).index_select(2, xs);
                if (torch::equal(out[i], want)) found = true, moved += (dy != 0 || dx != 0);
            }
        EXPECT_TRUE(found) << "image " << i << " is no shift of its input";
    }
    EXPECT_GT(moved, 0);  // 8 images with 25 offsets each: some moved

    DataOptions jitter;
    jitter.color_jitter = 0.2;
    const torch::Tensor in_unit = rows / 127.5 - 1, jittered = augment_patches(in_unit, m, jitter, rng);
    EXPECT_FALSE(torch::allclose(jittered, in_unit));
    EXPECT_LE(jittered.abs().max().item<float>(), 1.0f);  // stays in the pixel range
}

TEST(TrainData, BadDatasetsNameTheProblem) {
    TempDir dir;
    const ModelConfig m = tiny();
    auto error_of = [&](SyntheticSpec spec) -> std::string {
        spec.demos = 2, spec.steps = 6;
        const std::string path = dir / "bad.hdf5";
        write_synthetic_libero(path, spec);
        try {
            Dataset::load({path}, DataOptions{}, m, true);
        } catch (const Error& e) {
            return e.what();
        }
        return "no error";
    };
    SyntheticSpec s;
    s.omit = {"problem_info"};
    EXPECT_NE(error_of(s).find("problem_info"), std::string::npos);
    s = {}, s.omit = {"obs/ee_pos"};
    EXPECT_NE(error_of(s).find("missing dataset 'ee_pos'"), std::string::npos);
    s = {}, s.omit = {"obs/eye_in_hand_rgb"};
    EXPECT_NE(error_of(s).find("eye_in_hand_rgb"), std::string::npos);
    s = {}, s.widen = "actions";
    EXPECT_NE(error_of(s).find("data/demo_0/actions: expected shape (T, 7), got (6, 8)"), std::string::npos);
    s = {}, s.widen = "obs/ee_ori";
    EXPECT_NE(error_of(s).find("state keys give 9 values"), std::string::npos);
    s = {}, s.widen = "obs/agentview_rgb";
    EXPECT_NE(error_of(s).find("(T, H, W, 3)"), std::string::npos);
    s = {}, s.empty_demo = 1;
    EXPECT_NE(error_of(s).find("data/demo_1: demo is empty"), std::string::npos);
    s = {}, s.instruction = "...";
    EXPECT_NE(error_of(s).find("has no word"), std::string::npos);
    std::ofstream(dir / "text.hdf5") << "not hdf5";
    EXPECT_THROW(Dataset::load({dir / "text.hdf5"}, DataOptions{}, m, true), Error);
}

TEST(TrainConfigs, EveryVariantBuildsTheArchitectureItsNameSays) {
    struct Stage {
        Conditioning cond;
        PoseDecoder pose;
        bool frozen;
    };
    const std::map<std::string, std::vector<Stage>> expected = {
        {"baseline", {{Conditioning::baseline, PoseDecoder::none, false}}},
        {"lit", {{Conditioning::stage1, PoseDecoder::none, true}, {Conditioning::lit, PoseDecoder::latent, false}}},
        {"lit_no_stage1", {{Conditioning::lit, PoseDecoder::latent, false}}},
        {"lit_no_pose", {{Conditioning::stage1, PoseDecoder::none, true}, {Conditioning::lit, PoseDecoder::none, false}}},
        {"lit_direct_visual",
         {{Conditioning::stage1, PoseDecoder::none, true}, {Conditioning::lit_direct_visual, PoseDecoder::latent, false}}},
        {"lit_no_stage1_no_pose", {{Conditioning::lit, PoseDecoder::none, false}}},
        {"la4vla",
         {{Conditioning::language_state, PoseDecoder::none, true}, {Conditioning::baseline, PoseDecoder::none, false}}},
        {"baseline_pose", {{Conditioning::baseline, PoseDecoder::backbone, false}}},
    };
    std::set<std::string> seen, experiment;
    std::vector<fs::path> files;
    for (const char* dir : {"configs/train", "configs/experiment", "configs/experiment/premise"})
        for (const auto& entry : fs::directory_iterator(dir))
            if (entry.path().extension() == ".yaml" && entry.path().stem() != "premise") files.push_back(entry.path());
    std::set<std::string> premise;
    const TrainConfig recipe = train_config_from_yaml_file("configs/train/default.yaml");
    for (const fs::path& file : files) {
        SCOPED_TRACE(file.string());
        TrainConfig cfg;
        ASSERT_NO_THROW(cfg = train_config_from_yaml_file(file.string()));
        ASSERT_TRUE(expected.count(cfg.variant)) << "unknown variant " << cfg.variant;
        seen.insert(cfg.variant);
        const bool in_experiment = file.parent_path().filename() == "experiment";
        if (in_experiment) {
            // the paper's experiment: every variant at the shipped recipe's budget, data and sizes
            experiment.insert(cfg.variant);
            EXPECT_EQ(file.stem().string(), cfg.variant);
            EXPECT_EQ(cfg.steps, recipe.steps);
            EXPECT_EQ(cfg.batch_size, recipe.batch_size);
            EXPECT_EQ(cfg.flow_samples_per_obs, recipe.flow_samples_per_obs);
            EXPECT_EQ(cfg.lr, recipe.lr);
            EXPECT_EQ(cfg.warmup_steps, recipe.warmup_steps);
            EXPECT_EQ(cfg.seed, recipe.seed);
            EXPECT_EQ(cfg.data.shift_pixels, recipe.data.shift_pixels);
            EXPECT_EQ(cfg.data.color_jitter, recipe.data.color_jitter);
            EXPECT_EQ(to_json(cfg.model), to_json(recipe.model));
        }
        const bool in_premise = file.parent_path().filename() == "premise";
        if (in_premise) {
            // the premise experiment: the same variant at the same budget, on conv64x8 from the pretrained backbone
            const bool lit_arm = file.stem() == "lit_long" || file.stem() == "lit_switch";  // lit, one thing changed
            const TrainConfig paper = train_config_from_yaml_file("configs/experiment/" +
                                                                  (lit_arm ? std::string("lit") : file.stem().string()) + ".yaml");
            premise.insert(file.stem().string());
            EXPECT_EQ(cfg.variant, paper.variant);
            EXPECT_EQ(cfg.steps, file.stem() == "lit_long" ? 13333 : paper.steps);
            EXPECT_EQ(cfg.batch_size, paper.batch_size);
            EXPECT_EQ(cfg.lr, paper.lr);
            EXPECT_EQ(to_json(cfg.model), to_json(config_from_yaml_file("configs/models/conv64x8.yaml")));
            EXPECT_NE(cfg.backbone_init.find("backbone_conv64x8"), std::string::npos);
            if (file.stem() == "lit_long") {
                EXPECT_EQ(cfg.stage_steps().back(), paper.steps);  // the baseline's whole run
            }
            // only the switch ablation holds the expert at the switch
            EXPECT_EQ(cfg.stages.back().freeze_expert_steps, file.stem() == "lit_switch" ? 1000 : 0);
        }
        auto want = expected.at(cfg.variant);
        // a config that continues a finished run (init) trains the last stages of its variant
        if (!cfg.init.empty()) want.erase(want.begin(), want.end() - std::ptrdiff_t(std::min(want.size(), cfg.stages.size())));
        ASSERT_EQ(cfg.stages.size(), want.size());
        const auto steps = cfg.stage_steps();
        EXPECT_EQ(std::accumulate(steps.begin(), steps.end(), int64_t(0)), cfg.steps);
        if (want.size() == 2) {
            // the paper's 10K + 20K split everywhere but the shipped recipe's budget (docs/results.md: 4K + 6K),
            // which its pretrained-backbone lever keeps, and the three-hour recipe's longer leg (4K + 12K)
            const auto name = file.filename();
            const double first = in_experiment || name == "default.yaml" || name == "recipe_pretrained.yaml" ? 0.4
                                 : name == "recipe3h_leg.yaml" || (in_premise && name == "lit_long.yaml")   ? 0.25
                                                                                                             : 1.0 / 3.0;
            EXPECT_NEAR(double(steps[0]) / double(cfg.steps), first, 1e-3);
        }
        for (size_t k = 0; k < want.size(); ++k) {
            EXPECT_EQ(cfg.stages[k].conditioning, want[k].cond);
            EXPECT_EQ(cfg.stages[k].pose_decoder, want[k].pose);
            EXPECT_EQ(cfg.stages[k].freeze_backbone, want[k].frozen);
            // the model built for the stage has exactly the parts of the checkpoint format for that config
            ModelConfig c = cfg.stage_model(cfg.stages[k]);
            c.vocab_size = 5;
            TorchPolicy p(c);
            const auto names = named_tensors(p);
            EXPECT_EQ(names.count("interface.latents"), c.uses_interface() ? 1u : 0u);
            EXPECT_EQ(names.count("goal_encoder.fc1.weight"), c.conditioning == Conditioning::stage1 ? 1u : 0u);
            EXPECT_EQ(names.count("pose_decoder.fc2.weight"), want[k].pose != PoseDecoder::none ? 1u : 0u);
        }
    }
    EXPECT_EQ(seen.size(), expected.size());
    EXPECT_EQ(experiment.size(), expected.size());  // the experiment has every variant
    EXPECT_EQ(premise.size(), expected.size() + 2);  // and so has the premise experiment, with lit_long and lit_switch
}

// base: a config has its base's keys, each written key replacing the base's whole; paths stay the base's; a
// cycle of bases is refused.
TEST(TrainConfigs, ABaseConfigIsReplacedKeyByKey) {
    const TempDir dir;
    const fs::path sub = dir.path / "variants";
    fs::create_directories(sub);
    std::ofstream(dir / "base.yaml") << "variant: lit\nstage1_fraction: 0.25\nstages:\n"
                                        "  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}\n"
                                        "  - {name: stage2, conditioning: lit, pose_decoder: latent}\n"
                                        "model_config: configs/models/conv64.yaml\nsteps: 400\nlr: 1.0e-3\n"
                                        "data: {shift_pixels: 2, color_jitter: 0.2}\n";
    std::ofstream(sub / "baseline.yaml") << "base: ../base.yaml\nvariant: baseline\nsteps: 300\n"
                                            "stages:\n  - {name: train, conditioning: baseline, pose_decoder: none}\n"
                                            "data: {shift_pixels: 1}\n";
    const TrainConfig c = train_config_from_yaml_file((sub / "baseline.yaml").string());
    EXPECT_EQ(c.variant, "baseline");
    EXPECT_EQ(c.steps, 300);
    EXPECT_DOUBLE_EQ(c.lr, 1e-3);  // the base's
    ASSERT_EQ(c.stages.size(), 1u);
    EXPECT_EQ(c.stages[0].conditioning, Conditioning::baseline);
    EXPECT_EQ(c.data.shift_pixels, 1);
    EXPECT_DOUBLE_EQ(c.data.color_jitter, 0.0);  // the data map is replaced whole, not merged
    EXPECT_EQ(to_json(c.model), to_json(train_config_from_yaml_file("configs/train/default.yaml").model));
    EXPECT_EQ(c.precision, Precision::fp32);  // the default
    std::ofstream(dir / "bf16.yaml") << "base: base.yaml\nprecision: bf16\n";
    EXPECT_EQ(train_config_from_yaml_file(dir / "bf16.yaml").precision, Precision::bf16);
    std::ofstream(dir / "fp16.yaml") << "base: base.yaml\nprecision: fp16\n";
    EXPECT_THROW(train_config_from_yaml_file(dir / "fp16.yaml"), Error);
    // several bases merge left to right, each one's paths next to it, this file's keys last
    std::ofstream(sub / "model.yaml") << "model_config: configs/models/conv64x8.yaml\nsteps: 500\nlr: 2.0e-3\n";
    std::ofstream(sub / "both.yaml") << "base: [../base.yaml, model.yaml]\nlr: 5.0e-4\n";
    const TrainConfig both = train_config_from_yaml_file((sub / "both.yaml").string());
    EXPECT_EQ(both.variant, "lit");  // the first base's
    EXPECT_EQ(both.steps, 500);      // the second base's over the first's
    EXPECT_DOUBLE_EQ(both.lr, 5e-4); // this file's over both
    EXPECT_DOUBLE_EQ(both.data.color_jitter, 0.2);
    EXPECT_EQ(both.model.patch_size, config_from_yaml_file("configs/models/conv64x8.yaml").patch_size);
    EXPECT_NE(both.model.patch_size, c.model.patch_size);
    std::ofstream(dir / "empty.yaml") << "base: []\n";
    EXPECT_THROW(train_config_from_yaml_file(dir / "empty.yaml"), Error);
    std::ofstream(dir / "a.yaml") << "base: b.yaml\n";
    std::ofstream(dir / "b.yaml") << "base: a.yaml\n";
    EXPECT_THROW(train_config_from_yaml_file(dir / "a.yaml"), Error);
    std::ofstream(dir / "missing.yaml") << "base: nowhere.yaml\n";
    EXPECT_THROW(train_config_from_yaml_file(dir / "missing.yaml"), Error);
}

TEST(TrainConfigs, WarmupThenCosineSchedule) {
    TrainConfig cfg = tiny_variant("baseline");
    cfg.lr = 1e-3, cfg.warmup_steps = 10, cfg.min_lr_ratio = 0.1;
    EXPECT_NEAR(learning_rate(cfg, 0, 1000), 1e-4, 1e-12);     // linear warm-up from lr / warmup
    EXPECT_NEAR(learning_rate(cfg, 9, 1000), 1e-3, 1e-12);     // peak at the end of the warm-up
    EXPECT_NEAR(learning_rate(cfg, 505, 1000), 5.5e-4, 1e-5);  // cosine midpoint between lr and the floor
    EXPECT_NEAR(learning_rate(cfg, 1000, 1000), 1e-4, 1e-12);  // floor min_lr_ratio * lr
    for (int64_t s = 11; s < 1000; ++s) EXPECT_LE(learning_rate(cfg, s, 1000), learning_rate(cfg, s - 1, 1000));
}

// the trainer's CPU attention (its own forward and backward) against LibTorch's ops differentiated by autograd:
// outputs and the gradients of q, k and v, with padded keys, odd sizes, one and several heads, and threads
TEST(TrainModel, AttentionMatchesLibTorchOpsInValueAndGradient) {
    struct Case {
        int64_t B, nq, nk, d;
        int heads;
        bool padded;
    };
    for (int threads : {1, 2})
        for (const Case c : {Case{3, 5, 7, 16, 4, true}, Case{2, 8, 8, 12, 1, false}, Case{4, 1, 33, 64, 4, true},
                             Case{1, 40, 3, 8, 2, false}}) {
            SCOPED_TRACE("B " + std::to_string(c.B) + " nq " + std::to_string(c.nq) + " nk " + std::to_string(c.nk) +
                         " heads " + std::to_string(c.heads) + " threads " + std::to_string(threads));
            at::set_num_threads(threads);
            torch::manual_seed(c.B * 100 + c.nk);
            // q arrives as a non-contiguous chunk, as the layers' qkv projections give it
            const torch::Tensor qkv = torch::randn({c.B, c.nq, 3 * c.d});
            const torch::Tensor k0 = torch::randn({c.B, c.nk, c.d}), v0 = torch::randn({c.B, c.nk, c.d});
            torch::Tensor bias;
            if (c.padded) {  // the last keys of every other item padded, never all of them
                bias = torch::zeros({c.B, 1, 1, c.nk});
                for (int64_t b = 0; b < c.B; b += 2) bias[b].slice(-1, c.nk / 2 + 1) = -INFINITY;
            }
            const torch::Tensor upstream = torch::randn({c.B, c.nq, c.d});
            auto run = [&](bool reference) {
                torch::Tensor qkv_ = qkv.clone().requires_grad_(true), k = k0.clone().requires_grad_(true),
                              v = v0.clone().requires_grad_(true);
                const torch::Tensor q = qkv_.chunk(3, -1)[1];
                const torch::Tensor out = reference ? attend_reference(q, k, v, bias, c.heads) : attend(q, k, v, bias, c.heads);
                (out * upstream).sum().backward();
                return std::vector<torch::Tensor>{out.detach(), qkv_.grad(), k.grad(), v.grad()};
            };
            const auto mine = run(false), ref = run(true);
            const char* names[] = {"output", "dq", "dk", "dv"};
            for (size_t i = 0; i < mine.size(); ++i) {
                SCOPED_TRACE(names[i]);
                EXPECT_GT(ref[i].abs().max().item<float>(), 1e-2);  // not a comparison of zeros
                EXPECT_LT((mine[i] - ref[i]).abs().max().item<float>(), 2e-5);
            }
            if (c.padded) {  // padded keys get no gradient and take no weight
                EXPECT_EQ(mine[2][0].slice(0, c.nk / 2 + 1).abs().max().item<float>(), 0.0f);
            }
        }
    at::set_num_threads(1);
}

TEST(TrainModel, Bf16LinearIsTheFp32ProductOfRoundedOperands) {
    if (const std::string why = bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    // under Bf16Products, y = x W^T + b and its gradients dx = dy W, dW = dy^T x are the fp32 products of the
    // operands rounded to bf16 (fp32 accumulation): only the summation order may differ from LibTorch's
    auto round = [](const torch::Tensor& t) { return t.to(torch::kBFloat16).to(torch::kFloat32); };
    for (bool with_bias : {true, false}) {
        SCOPED_TRACE(with_bias ? "bias" : "no bias");
        torch::manual_seed(with_bias ? 3 : 4);
        torch::nn::Linear l(torch::nn::LinearOptions(24, 40).bias(with_bias));
        const torch::Tensor x0 = torch::randn({5, 3, 24}), upstream = torch::randn({5, 3, 40});
        torch::Tensor x = x0.clone().requires_grad_(true);
        torch::Tensor y;
        {
            const Bf16Products bf16(true);
            y = linear(l, x);
        }
        (y * upstream).sum().backward();
        ASSERT_EQ(y.sizes(), (std::vector<int64_t>{5, 3, 40}));
        const torch::Tensor W = l->weight.detach(), xr = round(x0).reshape({15, 24}), gr = round(upstream).reshape({15, 40});
        torch::Tensor want_y = torch::matmul(xr, round(W).t());
        if (with_bias) want_y = want_y + l->bias.detach();
        const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs = {
            {y.detach().reshape({15, 40}), want_y},
            {x.grad().reshape({15, 24}), torch::matmul(gr, round(W))},
            {l->weight.grad(), torch::matmul(gr.t(), xr)}};
        const char* names[] = {"y", "dx", "dW"};
        for (size_t i = 0; i < pairs.size(); ++i) {
            SCOPED_TRACE(names[i]);
            EXPECT_GT(pairs[i].second.abs().max().item<float>(), 1.0f);  // not a comparison of zeros
            EXPECT_LT((pairs[i].first - pairs[i].second).abs().max().item<float>(), 1e-4);
        }
        if (with_bias) EXPECT_LT((l->bias.grad() - upstream.sum(std::vector<int64_t>{0, 1})).abs().max().item<float>(), 1e-4);
        // and the products were rounded: the fp32 layer differs by bf16's error, and without the guard linear() is it
        const torch::Tensor fp32 = l->forward(x0).detach();
        EXPECT_GT((y.detach() - fp32).abs().max().item<float>(), 1e-3);
        EXPECT_TRUE(torch::equal(linear(l, x0).detach(), fp32));
    }
}

TEST(TrainModel, VariantsStartFromTheSameBackbone) {
    const TrainConfig base = tiny_variant("baseline"), lit_cfg = tiny_variant("lit");
    TorchPolicy a = build_stage_model(base, 0, 20, nullptr), b = build_stage_model(lit_cfg, 0, 20, nullptr);
    const auto ta = snapshot(a, "backbone."), tb = snapshot(b, "backbone.");
    ASSERT_EQ(ta.size(), tb.size());
    for (const auto& [name, t] : ta) EXPECT_TRUE(torch::equal(t, tb.at(name))) << name;
    // DiT-style zero init: gates and the output layer start at zero
    EXPECT_EQ(named_tensors(a).at("expert.action_out.weight").abs().sum().item<float>(), 0.0f);
    EXPECT_EQ(named_tensors(a).at("expert.layers.0.ada.weight").abs().sum().item<float>(), 0.0f);
}

TEST(TrainModel, LitHasNoDirectVisualPath) {
    // with the interface's cross-attentions silenced, the latents no longer read the backbone and a lit expert
    // no longer sees the images (they reach it only through the latents); with direct visual access it still does
    for (auto cond : {Conditioning::lit, Conditioning::lit_direct_visual}) {
        ModelConfig c = tiny();
        c.conditioning = cond, c.vocab_size = 10;
        TorchPolicy p(c);
        randomise(p, 3);
        Batch b;
        b.tokens = torch::tensor({{1, 2, 3}}, torch::kInt64);
        b.lang_mask = torch::ones({1, 3}, torch::kBool);
        b.state = torch::randn({1, 8});
        b.goal = torch::randn({1, 8});
        b.patches = torch::rand({1, c.visual_tokens(), c.patch_dim()});
        const torch::Tensor noise = torch::randn({1, c.horizon, c.action_dim});
        auto image_effect = [&] {
            Batch other = b;
            other.patches = -b.patches;
            return (p->sample(b, noise) - p->sample(other, noise)).abs().max().item<float>();
        };
        EXPECT_GT(image_effect(), 1e-4);
        {
            torch::NoGradGuard g;
            for (auto& [name, t] : named_tensors(p))
                if (name.find(".ca_vis.out.") != std::string::npos || name.find(".ca_sem.out.") != std::string::npos)
                    t.zero_();
        }
        if (cond == Conditioning::lit) {
            EXPECT_EQ(image_effect(), 0.0f);
        } else {
            EXPECT_GT(image_effect(), 1e-4);
        }
        EXPECT_EQ(p->encode(b, true).cond.kv[0].size(1), c.n_latents + (cond == Conditioning::lit ? 0 : c.visual_tokens()));
    }
}

TEST(TrainRun, FewStepsLowerTheLoss) {
    TempDir dir;
    const auto files = two_tasks(dir);
    TrainConfig cfg = tiny_variant("baseline", 60);
    cfg.lr = 2e-3;
    Dataset d = Dataset::load(files, cfg.data, cfg.model, true);
    const Normalization norm = d.compute_statistics();
    d.set_vocabulary(d.build_vocabulary());
    std::vector<int64_t> idx(d.size());
    std::iota(idx.begin(), idx.end(), 0);
    const Batch eval = d.batch(idx, norm, true);
    std::optional<TorchPolicy> model;
    auto eval_loss = [&] {
        torch::NoGradGuard g;
        torch::manual_seed(7);
        return (*model)->loss(eval, 4, cfg.pose_weight, false).action.item<double>();
    };
    double before = 0;
    TrainOptions o = quiet(files, dir / "run");
    o.on_stage_start = [&](const StageSpec&, TorchPolicy& p) { model.emplace(p), before = eval_loss(); };
    const TrainResult r = run_training(cfg, o);
    const double after = eval_loss();
    EXPECT_LT(after, 0.8 * before) << "before " << before << " after " << after;
    EXPECT_EQ(r.log.size(), 60u);
    EXPECT_TRUE(fs::exists(r.final_checkpoint));
}

// the reaching set with two targets (synthetic.h): per split, one file per target, each with its instruction.
// blank: no image shows where the targets are; same_instruction: no instruction says which one to reach.
std::vector<std::string> two_target_files(const TempDir& dir, const std::string& split, int demos, uint64_t seed,
                                          bool blank, bool same_instruction) {
    std::vector<std::string> files;
    for (int reach = 0; reach < 2; ++reach) {
        SyntheticSpec s;
        s.two_targets = true, s.reach = reach, s.blank_images = blank;
        s.demos = demos, s.steps = 6, s.image_size = 16, s.seed = seed + uint64_t(reach);
        s.instruction = same_instruction ? "reach the square" : reach == 0 ? "reach the red square" : "reach the green square";
        files.push_back(dir / (split + std::to_string(reach) + (blank ? "_blank" : "") + (same_instruction ? "_same" : "") + ".hdf5"));
        write_synthetic_libero(files.back(), s);
    }
    return files;
}

// mean |first action - the demonstration's| over x and y (the coordinates the images show) at each held-out
// demo's first step, from the engine's chunks: what a robot served this checkpoint would do
double heldout_reach_error(const std::string& checkpoint, const std::vector<std::string>& files) {
    const auto policy = Policy::load(checkpoint);
    double err = 0;
    int n = 0;
    for (const std::string& file : files) {
        H5::H5File f(file, H5F_ACC_RDONLY);
        std::string info;
        H5::Attribute a = f.openGroup("data").openAttribute("problem_info");
        a.read(a.getStrType(), info);
        const std::string instruction = nlohmann::json::parse(info)["language_instruction"];
        for (int i = 0;; ++i) {
            const std::string demo = "data/demo_" + std::to_string(i);
            if (!f.nameExists(demo)) break;
            auto first_row = [&](const std::string& key, auto& out) {  // row t = 0 of a (T, ...) dataset
                H5::DataSet ds = f.openDataSet(demo + "/" + key);
                H5::DataSpace space = ds.getSpace();
                std::vector<hsize_t> dims(space.getSimpleExtentNdims());
                space.getSimpleExtentDims(dims.data());
                std::vector<hsize_t> count = dims, start(dims.size(), 0);
                count[0] = 1;
                space.selectHyperslab(H5S_SELECT_SET, count.data(), start.data());
                out.resize(space.getSelectNpoints());
                H5::DataSpace mem(int(count.size()), count.data());
                ds.read(out.data(), std::is_same_v<typename std::decay_t<decltype(out)>::value_type, float>
                                        ? H5::PredType::NATIVE_FLOAT : H5::PredType::NATIVE_UINT8, mem, space);
            };
            std::vector<uint8_t> agent, wrist;
            std::vector<float> pos, ori, grip, action;
            first_row("obs/agentview_rgb", agent), first_row("obs/eye_in_hand_rgb", wrist);
            first_row("obs/ee_pos", pos), first_row("obs/ee_ori", ori), first_row("obs/gripper_states", grip);
            first_row("actions", action);
            Observation o;
            o.instruction = instruction;
            o.state = pos, o.state.insert(o.state.end(), ori.begin(), ori.end()), o.state.insert(o.state.end(), grip.begin(), grip.end());
            o.images = {{"agentview", ImageEncoding::raw_rgb8, 16, 16, agent}, {"wrist", ImageEncoding::raw_rgb8, 16, 16, wrist}};
            o.seed = 500 + uint64_t(n);
            const ActionChunk c = policy->infer(o);
            EXPECT_TRUE(c.ok()) << c.error;
            if (!c.ok()) return 1e9;
            for (int k = 0; k < 2; ++k) err += std::abs(c.actions[k] - action[k]);
            n += 2;
        }
    }
    return err / n;
}

TEST(TrainRun, PoliciesUseTheImageForWhereAndTheInstructionForWhich) {
    // two tasks on the same scenes (a red and a green square at random places): the instruction says which to
    // reach, only the images say where. lit (both stages) and the baseline must beat two controls trained and
    // tested without one of the two, by a clear margin, on scenes none of them trained on
    TempDir dir;
    const int train_demos = 160, test_demos = 24;
    auto train = [&](const std::string& variant, bool blank, bool same_instruction) {
        TrainConfig cfg = tiny_variant(variant, 1500);  // 600 steps learn neither (all four ~1.1-1.2)
        cfg.model.patch_size = 4, cfg.model.d_model = 48;  // 16 patches per camera: a square's place shows in which
        cfg.lr = 3e-3, cfg.warmup_steps = 20, cfg.batch_size = 32;  // 16 learns nothing in 1,500 steps
        const auto files = two_target_files(dir, "train", train_demos, 100, blank, same_instruction);
        const TrainResult r = run_training(cfg, quiet(files, dir / (variant + std::to_string(blank) + std::to_string(same_instruction))));
        return heldout_reach_error(r.final_checkpoint, two_target_files(dir, "test", test_demos, 900, blank, same_instruction));
    };
    const double lit = train("lit", false, false), baseline = train("baseline", false, false);
    const double image_blind = train("baseline", true, false), instruction_blind = train("baseline", false, true);
    std::printf("held-out |a - a*| (x, y): lit %.3f, baseline %.3f, image-blind %.3f, instruction-blind %.3f\n", lit,
                baseline, image_blind, instruction_blind);
    const double control = std::min(image_blind, instruction_blind);
    EXPECT_LT(lit, 0.6 * control);
    EXPECT_LT(baseline, 0.6 * control);
}

TEST(TrainRun, Stage1FreezesTheBackboneAndNeedsNoImages) {
    TempDir dir;
    // no camera in the files at all: Stage 1 must not read them
    const auto files = two_tasks(dir, {"obs/agentview_rgb", "obs/eye_in_hand_rgb"});
    TrainConfig cfg = tiny_variant("lit", 9);
    cfg.stages.resize(1);  // Stage 1 alone
    cfg.stages[0].fraction = 1.0;
    std::map<std::string, torch::Tensor> at_start;
    TrainOptions o = quiet(files, dir / "run");
    o.on_stage_start = [&](const StageSpec&, TorchPolicy& p) { at_start = snapshot(p, ""); };
    const TrainResult r = run_training(cfg, o);
    const Checkpoint ck = Checkpoint::open(r.stage_checkpoints.at(0));
    int backbone = 0, moved = 0;
    for (const auto& [name, t] : at_start) {
        const torch::Tensor now = from_view(ck.tensor(name));
        if (name.rfind("backbone.", 0) == 0) {
            EXPECT_TRUE(torch::equal(now, t)) << name << " changed";
            ++backbone;
        } else {
            moved += !torch::equal(now, t);
        }
    }
    EXPECT_GT(backbone, 10);
    EXPECT_GT(moved, 10);  // the expert and goal encoder did train
    EXPECT_EQ(ck.tensors().count("goal_encoder.fc3.weight"), 1u);
    // the full lit run needs the cameras for Stage 2 and says so
    EXPECT_THROW(run_training(tiny_variant("lit", 9), quiet(files, dir / "run2")), Error);
}

TEST(TrainRun, Stage1LearnsTheChunkFromTheGoalAndCannotWithoutIt) {
    // synthetic reaching (synthetic.h): each demo drives towards its own random target, which no state, word or
    // (here absent) image shows. Given s_t and g = s_{t+H}, the chunk is determined (the hand closes a fixed
    // fraction of the way per step, so g fixes the target); without g it is not. LIT's Stage 1 must fit it nearly
    // exactly; the goal-free LA4VLA Stage 1, trained the same way, must not; and the goal-conditioned model must
    // lose its fit when g is withheld at probe time.
    TempDir dir;
    auto reach_files = [&](const std::string& name, uint64_t seed) {
        SyntheticSpec s;
        s.demos = 64, s.steps = 16, s.seed = seed, s.omit = {"obs/agentview_rgb", "obs/eye_in_hand_rgb"};
        write_synthetic_libero(dir / name, s);
        return std::vector<std::string>{dir / name};
    };
    const auto train_files = reach_files("train.hdf5", 11), heldout_files = reach_files("heldout.hdf5", 9011);
    auto stage1 = [&](const std::string& variant) {
        TrainConfig cfg = tiny_variant(variant, 800);
        cfg.stages.resize(1), cfg.stages[0].fraction = 1.0;
        cfg.lr = 3e-3, cfg.warmup_steps = 40, cfg.batch_size = 32, cfg.log_every = 100;
        const TrainResult r = run_training(cfg, quiet(train_files, dir / variant));
        return r.stage_checkpoints.at(0);
    };
    const std::string lit = stage1("lit"), la4vla = stage1("la4vla");
    auto probe = [&](const std::string& ckpt, ProbeGoal goal) {
        LoadedPolicy p = load_torch_policy(ckpt);
        Dataset d = Dataset::load(heldout_files, {}, p.policy->c, false);
        d.set_vocabulary(p.vocabulary);
        ProbeOptions o;
        o.samples = 512, o.goal = goal;
        return probe_policy(p.policy, d, p.norm, o);
    };
    const ProbeResult with_goal = probe(lit, ProbeGoal::given), withheld = probe(lit, ProbeGoal::withheld);
    const ProbeResult goal_free = probe(la4vla, ProbeGoal::given);
    for (const auto* r : {&with_goal, &withheld, &goal_free})
        std::printf("held-out: flow loss %.4f (tau bands %.4f %.4f %.4f %.4f), sampled chunk mse %.4f (x %.4f y %.4f z %.4f grip %.4f)\n",
                    r->flow_loss_mean, r->flow_loss_by_tau[0], r->flow_loss_by_tau[1], r->flow_loss_by_tau[2],
                    r->flow_loss_by_tau[3], r->chunk_mse_mean, r->chunk_mse[0], r->chunk_mse[1], r->chunk_mse[2], r->chunk_mse[6]);
    // x, y, z carry the target; the goal-free model can only guess them
    for (int a = 0; a < 3; ++a) {
        EXPECT_LT(with_goal.chunk_mse[size_t(a)], 0.2 * goal_free.chunk_mse[size_t(a)]) << "dimension " << a;
        EXPECT_LT(with_goal.chunk_mse[size_t(a)], 0.2 * withheld.chunk_mse[size_t(a)]) << "dimension " << a;
    }
    EXPECT_LT(with_goal.chunk_mse_mean, 0.1);
    // the flow loss falls with g too, but not to zero: its tau -> 1 band magnifies what error is left
    EXPECT_LT(with_goal.flow_loss_mean, 0.8 * goal_free.flow_loss_mean);
    EXPECT_GT(with_goal.flow_loss_by_tau[3], 2 * with_goal.flow_loss_by_tau[0]);
}

TEST(TrainRun, Stage2StartsFromTheStage1Expert) {
    TempDir dir;
    const auto files = two_tasks(dir);
    const TrainConfig cfg = tiny_variant("lit", 6);
    int checked = 0;
    TrainOptions o = quiet(files, dir / "run");
    o.on_stage_start = [&](const StageSpec& s, TorchPolicy& p) {
        if (s.name != "stage2") return;
        const Checkpoint stage1 = Checkpoint::open(dir / "run/stage1.safetensors");
        for (auto& [name, t] : named_tensors(p))
            if (name.rfind("expert.", 0) == 0 || name.rfind("backbone.", 0) == 0) {
                EXPECT_TRUE(torch::equal(t.detach(), from_view(stage1.tensor(name)))) << name;
                ++checked;
            }
        // and the Stage-1 expert really trained (it is not the zero init)
        EXPECT_GT(from_view(stage1.tensor("expert.action_out.weight")).abs().sum().item<float>(), 0.0f);
    };
    const TrainResult r = run_training(cfg, o);
    EXPECT_GT(checked, 40);
    ASSERT_EQ(r.stage_checkpoints.size(), 2u);
    const Checkpoint final_ck = Checkpoint::open(r.final_checkpoint);
    EXPECT_EQ(final_ck.metadata().at("variant"), "lit");
    EXPECT_EQ(final_ck.metadata().at("stage"), "stage2");
    EXPECT_EQ(final_ck.metadata().at("step"), "6");
}

TEST(TrainRun, TheSwitchAblationKeepsTheStage1ExpertForItsFirstStage2Steps) {
    TempDir dir;
    TrainConfig cfg = tiny_variant("lit", 12);
    cfg.checkpoint_every = 1;  // every step's model, to see when the expert starts to move
    cfg.stages[1].freeze_expert_steps = 3;
    ASSERT_GT(cfg.stage_steps()[1], 4);
    const TrainResult r = run_training(cfg, quiet(two_tasks(dir), dir / "run"));
    const Checkpoint stage1 = Checkpoint::open(r.stage_checkpoints.at(0));
    auto expert_moved = [&](int stage2_step) {
        const Checkpoint c = Checkpoint::open(dir / ("run/checkpoints/stage2_step" + std::to_string(stage2_step) + ".safetensors"));
        int compared = 0;
        bool moved = false;
        for (const auto& [name, view] : stage1.tensors())
            if (name.rfind("expert.", 0) == 0) ++compared, moved |= !torch::equal(from_view(c.tensor(name)), from_view(stage1.tensor(name)));
        EXPECT_GT(compared, 10);
        return moved;
    };
    // after 3 Stage-2 steps the expert is still Stage 1's, while the interface trained; after the 4th it moves
    EXPECT_FALSE(expert_moved(3));
    EXPECT_TRUE(expert_moved(4));
    const Checkpoint s1 = Checkpoint::open(dir / "run/checkpoints/stage2_step1.safetensors"),
                     s3 = Checkpoint::open(dir / "run/checkpoints/stage2_step3.safetensors");
    EXPECT_FALSE(torch::equal(from_view(s1.tensor("interface.latents")), from_view(s3.tensor("interface.latents"))));
    // a freeze as long as the stage is refused
    TrainConfig whole = cfg;
    whole.stages[1].freeze_expert_steps = whole.stage_steps()[1];
    EXPECT_THROW(whole.validate(), Error);
}

TEST(TrainRun, InitContinuesAFinishedPolicyWithItsVocabularyAndNormalisation) {
    TempDir dir;
    const TrainResult first = run_training(tiny_variant("lit", 6), quiet(two_tasks(dir), dir / "first"));
    const Checkpoint a = Checkpoint::open(first.final_checkpoint);
    // other data: one task with other layouts (other statistics) and fewer words than the first run's vocabulary
    SyntheticSpec c;
    c.demos = 3, c.steps = 12, c.image_size = 24, c.instruction = "pick up the red cube", c.seed = 9;
    write_synthetic_libero(dir / "c.hdf5", c);
    TrainConfig cfg = tiny_variant("lit", 3);
    cfg.stages.erase(cfg.stages.begin());  // Stage 2 only, continued
    cfg.init = first.final_checkpoint;
    int checked = 0;
    TrainOptions o = quiet({dir / "c.hdf5"}, dir / "second");
    o.on_stage_start = [&](const StageSpec&, TorchPolicy& p) {
        for (auto& [name, t] : named_tensors(p)) {  // every tensor starts where the first run ended
            EXPECT_TRUE(torch::equal(t.detach().cpu(), from_view(a.tensor(name)))) << name;
            ++checked;
        }
    };
    const TrainResult second = run_training(cfg, o);
    EXPECT_EQ(checked, int(a.tensors().size()));
    const Checkpoint b = Checkpoint::open(second.final_checkpoint);
    EXPECT_EQ(b.metadata().at("vocabulary"), a.metadata().at("vocabulary"));
    EXPECT_EQ(b.metadata().at("normalization"), a.metadata().at("normalization"));
    EXPECT_FALSE(torch::equal(from_view(b.tensor("interface.latents")), from_view(a.tensor("interface.latents"))));  // it trained
    // a checkpoint of another size is refused, naming a tensor
    TrainConfig wider = cfg;
    wider.model.d_model *= 2;
    try {
        run_training(wider, quiet({dir / "c.hdf5"}, dir / "third"));
        ADD_FAILURE() << "a mis-sized init checkpoint was accepted";
    } catch (const lit::Error& e) {
        EXPECT_NE(std::string(e.what()).find("has another shape"), std::string::npos) << e.what();
    }
}

TEST(TrainRun, ResumeAfterInterruptionGivesTheSameModel) {
    TempDir dir;
    const auto files = two_tasks(dir);
    TrainConfig cfg = tiny_variant("lit", 8);
    cfg.checkpoint_every = 2;
    const TrainResult whole = run_training(cfg, quiet(files, dir / "whole"));
    const Checkpoint ref = Checkpoint::open(whole.final_checkpoint);
    for (int64_t stop : {1, 3, 5}) {  // inside stage 1, at its end, inside stage 2
        SCOPED_TRACE(stop);
        const std::string out = dir / ("cut" + std::to_string(stop));
        TrainOptions o = quiet(files, out);
        o.stop_after = stop;
        EXPECT_TRUE(run_training(cfg, o).stopped);
        o.stop_after = -1, o.resume = true;
        const TrainResult r = run_training(cfg, o);
        const Checkpoint ck = Checkpoint::open(r.final_checkpoint);
        for (const auto& [name, v] : ref.tensors())
            EXPECT_TRUE(torch::allclose(from_view(ck.tensor(name)), from_view(v), 1e-6, 1e-7)) << name;
        EXPECT_EQ(read_log(out + "/train_log.jsonl", 1000).size(), 8u);  // one row per step, none twice
    }
    // what a person gets: log, plot, periodic checkpoints
    EXPECT_FALSE(cv::imread(dir / "whole/loss.png").empty());
    EXPECT_TRUE(fs::exists(dir / "whole/checkpoints/stage2_step2.safetensors"));
}

// lit-train as a child process; returns its exit status.
int run_lit_train(std::vector<std::string> args) {
    args.insert(args.begin(), LIT_TRAIN_BIN);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t pid = fork();
    if (pid == 0) {
        execv(LIT_TRAIN_BIN, argv.data());
        _exit(127);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(TrainRun, Bf16ProductsFollowTheFp32RunAndServeUnchanged) {
    if (const std::string why = bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    // lit, both stages, images and the pose loss at the tiny size, the same seed in fp32 and in bf16: the first
    // step sees the same weights and batch, so its loss differs only by bf16's rounding; later the runs drift
    // apart by far less than training moves the weights; the bf16 run's checkpoint is an ordinary fp32 one
    TempDir dir;
    const auto files = two_tasks(dir);
    auto train = [&](Precision p, const std::string& out) {
        TrainConfig cfg = tiny_variant("lit", 12);
        cfg.precision = p;
        std::map<std::string, torch::Tensor> start;
        TrainOptions o = quiet(files, dir / out);
        o.on_stage_start = [&](const StageSpec&, TorchPolicy& m) {
            if (start.empty()) start = snapshot(m, "");  // the first stage's initial weights
        };
        const TrainResult r = run_training(cfg, o);
        return std::pair{r, start};
    };
    const auto [fp32, start] = train(Precision::fp32, "fp32");
    const auto [bf16, unused] = train(Precision::bf16, "bf16");
    const auto a = read_log(dir / "fp32/train_log.jsonl", 1000), b = read_log(dir / "bf16/train_log.jsonl", 1000);
    ASSERT_EQ(a.size(), 12u);
    ASSERT_EQ(b.size(), 12u);
    // the products were rounded (the first step's loss may agree: adaLN-Zero starts the expert's output at zero)
    EXPECT_TRUE(std::any_of(a.begin(), a.end(), [&, i = 0](const LogRow& r) mutable { return r.loss != b[i++].loss; }));
    EXPECT_NEAR(b[0].loss, a[0].loss, 0.01 * std::abs(a[0].loss));
    for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(b[i].loss, a[i].loss, 0.05 * std::abs(a[i].loss)) << i;

    const Checkpoint ca = Checkpoint::open(fp32.final_checkpoint), cb = Checkpoint::open(bf16.final_checkpoint);
    double travelled = 0, apart = 0;
    for (const auto& [name, t0] : start) {
        if (!ca.tensors().count(name)) continue;  // Stage 1's goal encoder
        const torch::Tensor ta = from_view(ca.tensor(name)), tb = from_view(cb.tensor(name));
        EXPECT_EQ(cb.tensor(name).shape, ca.tensor(name).shape) << name;
        travelled += (ta - t0).pow(2).sum().item<double>(), apart += (ta - tb).pow(2).sum().item<double>();
    }
    EXPECT_GT(travelled, 0.0);
    EXPECT_LT(std::sqrt(apart), 0.25 * std::sqrt(travelled));
    // the engine loads and runs the bf16-trained policy as any other
    const auto engine = Policy::load(bf16.final_checkpoint);
    EXPECT_EQ(engine->config().n_latents, ca.tensor("interface.latents").shape[0]);
}

TEST(TrainDistributed, TwoRanksOfHalfBatchesFollowOneRankOfTheWholeBatch) {
    // lit (both stages, images, pose loss) at the tiny size: 1 rank x batch 8 against --nproc 2 (2 x 4 rows of the
    // same global batch, gradients all-reduced through Gloo). Bitwise equality is not expected: the two
    // reductions sum in another order and AdamW's first steps turn near-zero gradients into +-lr updates.
    TempDir dir;
    const auto files = two_tasks(dir);
    auto train = [&](const std::string& out, std::vector<std::string> extra) {
        std::vector<std::string> args = {"train", "--config", "configs/train/lit.yaml", "--model", "configs/models/tiny.yaml",
                                         "--steps", "8", "--batch-size", "8", "--flow-samples", "2", "--log-every", "1",
                                         "--threads", "1", "--no-progress", "--out", out, "--data"};
        args.insert(args.end(), files.begin(), files.end());
        args.insert(args.end(), extra.begin(), extra.end());
        return run_lit_train(args);
    };
    ASSERT_EQ(train(dir / "one", {}), 0);
    ASSERT_EQ(train(dir / "two", {"--nproc", "2"}), 0);
    const auto one = read_log(dir / "one/train_log.jsonl", 1000), two = read_log(dir / "two/train_log.jsonl", 1000);
    ASSERT_EQ(one.size(), 8u);
    ASSERT_EQ(two.size(), 8u);  // rank 0 alone writes the log: one row per step
    // step 1: the same weights see the same global batch, so the averaged loss is the whole batch's
    EXPECT_NEAR(two[0].loss, one[0].loss, 1e-5 * std::abs(one[0].loss));
    for (size_t i = 0; i < one.size(); ++i) EXPECT_NEAR(two[i].loss, one[i].loss, 0.02 * std::abs(one[i].loss)) << i;

    // the weights moved by training, and the two runs moved them the same way: the distance between the runs is a
    // small fraction of the distance travelled (sharding wrongly, e.g. both ranks on the same rows, is not)
    const Checkpoint a = Checkpoint::open(dir / "one/model.safetensors"), b = Checkpoint::open(dir / "two/model.safetensors");
    const Checkpoint start = Checkpoint::open(dir / "one/stage1.safetensors");
    double apart = 0, travelled = 0;
    for (const auto& [name, v] : a.tensors()) {
        const torch::Tensor ta = from_view(v), tb = from_view(b.tensor(name));
        apart += (ta - tb).square().sum().item<double>();
        if (start.tensors().count(name)) travelled += (ta - from_view(start.tensor(name))).square().sum().item<double>();
    }
    EXPECT_GT(travelled, 0);
    EXPECT_LT(std::sqrt(apart), 0.05 * std::sqrt(travelled));
    EXPECT_FALSE(fs::exists(dir / "two/resume"));  // a finished run leaves no resume state, on any rank
}

TEST(TrainDistributed, BadMasterAddressesAreRefused) {
    EXPECT_EQ(parse_master("10.0.0.2:29500"), (std::pair<std::string, uint16_t>{"10.0.0.2", 29500}));
    for (const std::string bad : {"10.0.0.2", ":29500", "host:0", "host:70000", "host:12ab"})
        EXPECT_THROW(parse_master(bad), Error) << bad;
    EXPECT_THROW(DataParallel(2, 2, "127.0.0.1:29500"), Error);  // rank outside the world
}

TEST(TrainParity, EveryVariantMatchesTheEngine) {
    // every stage model of every variant, in both couplings: random weights, written by the trainer, loaded by
    // the engine, and both forwards run on the same raw inputs and noise seeds
    TempDir dir;
    const std::vector<std::string> vocab = {"<unk>", "cube", "on", "pick", "plate", "put", "red", "the", "up"};
    const Tokenizer tok(vocab);
    const std::vector<std::string> instructions = {"pick up the red cube", "put the cube on the plate please", "cube"};
    Normalization norm;
    for (int i = 0; i < 8; ++i) norm.state_mean.push_back(0.1f * i), norm.state_std.push_back(0.5f + 0.1f * i);
    for (int i = 0; i < 7; ++i) norm.action_mean.push_back(-0.05f * i), norm.action_std.push_back(0.3f + 0.2f * i);
    const int side = 24;  // larger than image_size: both sides resize with INTER_AREA
    std::set<std::string> seen;
    int models = 0;
    for (const auto& entry : fs::directory_iterator("configs/train")) {
        const TrainConfig cfg = train_config_from_yaml_file(entry.path().string());
        for (const auto& stage : cfg.stages)
            for (auto [coupling, stem, groups] : {std::tuple{Coupling::cross, VisualStem::patch, 0}, {Coupling::joint, VisualStem::patch, 0},
                                                  {Coupling::cross, VisualStem::conv, 0}, {Coupling::cross, VisualStem::conv, 2}}) {
                ModelConfig c = tiny();
                c.conditioning = stage.conditioning, c.pose_decoder = stage.pose_decoder, c.coupling = coupling;
                c.visual_stem = stem, c.stem_width = 4, c.stem_groups = groups;
                c.vocab_size = int(vocab.size());
                if (stem == VisualStem::conv && !c.uses_images()) continue;  // the stem is only ever run on images
                const std::string key = to_string(c.conditioning) + "/" + to_string(c.pose_decoder) + "/" +
                                        to_string(coupling) + "/" + to_string(stem) + "/groups " + std::to_string(groups);
                if (!seen.insert(key).second) continue;
                SCOPED_TRACE(key);
                TorchPolicy p(c);
                randomise(p, 11 + uint64_t(models++));
                const std::string path = dir / "parity.safetensors";
                save_policy(p, path, norm, vocab, {{"variant", cfg.variant}});
                const auto engine = Policy::load(path);

                const int B = int(instructions.size()), S = 8;
                std::vector<std::vector<uint8_t>> pixels;
                std::vector<Observation> obs(B);
                Batch b;
                int T = 0;
                for (const auto& s : instructions) T = std::max(T, int(tok.encode(s, c.max_lang_tokens).size()));
                b.tokens = torch::zeros({B, T}, torch::kInt64);
                b.lang_mask = torch::zeros({B, T}, torch::kBool);
                b.state = torch::empty({B, S}), b.goal = torch::empty({B, S});
                b.patches = torch::empty({B, c.visual_tokens(), c.patch_dim()});
                torch::Tensor noise = torch::empty({B, c.horizon, c.action_dim});
                std::vector<uint8_t> patch_px(size_t(c.patches_per_camera()) * c.patch_dim());
                for (int i = 0; i < B; ++i) {
                    Observation& o = obs[i];
                    o.instruction = instructions[i];
                    o.seed = 1000 + uint64_t(i);
                    std::vector<float> r(2 * S);
                    gaussian_noise(77 + uint64_t(i), r.data(), r.size());
                    o.state.assign(r.begin(), r.begin() + S);
                    o.goal = std::vector<float>(r.begin() + S, r.end());
                    const auto ids = tok.encode(o.instruction, c.max_lang_tokens);
                    for (size_t t = 0; t < ids.size(); ++t) b.tokens[i][int64_t(t)] = ids[t], b.lang_mask[i][int64_t(t)] = true;
                    for (int s = 0; s < S; ++s) {
                        b.state[i][s] = (o.state[s] - norm.state_mean[s]) / norm.state_std[s];
                        b.goal[i][s] = ((*o.goal)[s] - norm.state_mean[s]) / norm.state_std[s];
                    }
                    for (size_t cam = 0; cam < c.cameras.size(); ++cam) {
                        std::vector<uint8_t> img(size_t(side) * side * 3);
                        for (size_t k = 0; k < img.size(); ++k) img[k] = uint8_t((k * 31 + i * 17 + cam * 101) % 256);
                        image_to_patch_pixels(img.data(), side, side, c, false, patch_px.data());
                        const int P = c.patches_per_camera();
                        b.patches[i].slice(0, int64_t(cam) * P, int64_t(cam + 1) * P) =
                            torch::from_blob(patch_px.data(), {P, c.patch_dim()}, torch::kUInt8).to(torch::kFloat32) / 127.5f - 1.0f;
                        pixels.push_back(std::move(img));
                        o.images.push_back({c.cameras[cam], ImageEncoding::raw_rgb8, side, side, pixels.back()});
                    }
                    gaussian_noise(o.seed, noise[i].data_ptr<float>(), size_t(c.horizon) * c.action_dim);
                }
                // pixels may have reallocated: rebind the spans
                for (int i = 0, k = 0; i < B; ++i)
                    for (auto& img : obs[i].images) img.bytes = pixels[size_t(k++)];

                torch::Tensor goal_hat;
                const torch::Tensor actions = p->sample(b, noise, &goal_hat);
                const auto chunks = engine->infer(obs);
                // the comparison is not vacuous: requests give clearly different chunks
                EXPECT_GT((actions[0] - actions[1]).abs().max().item<float>(), 1e-2);
                for (int i = 0; i < B; ++i) {
                    ASSERT_TRUE(chunks[i].ok()) << chunks[i].error;
                    float worst = 0;
                    for (int h = 0; h < c.horizon; ++h)
                        for (int a = 0; a < c.action_dim; ++a) {
                            const float mine = actions[i][h][a].item<float>() * norm.action_std[a] + norm.action_mean[a];
                            worst = std::max(worst, std::abs(mine - chunks[i].actions[size_t(h) * c.action_dim + a]));
                        }
                    EXPECT_LT(worst, 1e-4) << "request " << i;
                    ASSERT_EQ(chunks[i].goal_pose.empty(), c.pose_decoder == PoseDecoder::none);
                    for (int s = 0; s < S && goal_hat.defined(); ++s)
                        EXPECT_NEAR(goal_hat[i][s].item<float>() * norm.state_std[s] + norm.state_mean[s],
                                    chunks[i].goal_pose[size_t(s)], 1e-4);
                }
            }
    }
    // 7 distinct stage models across the variants, two couplings each; the 5 that read images also with the conv
    // stem, without and with its GroupNorm
    EXPECT_EQ(seen.size(), 2u * 7 + 2 * 5);
}

// the loss plot marks where the second stage began (the last step of the first, not the second's first logged
// step) and labels the step axis: pixels read back from the PNG
TEST(TrainReport, LossPlotMarksTheStageBoundaryAndTicksTheStepAxis) {
    std::vector<LogRow> rows;
    for (int64_t s : {5, 10, 13}) rows.push_back({"stage1", s, s, 1.0, 1.0 / double(s), -1, 1e-3, 1, 1});
    for (int64_t s : {10, 20}) rows.push_back({"stage2", 13 + s, s, 0.5, 0.5 / double(s), 0.1, 1e-3, 1, 1});
    const fs::path png = fs::temp_directory_path() / ("lit_loss_" + std::to_string(::getpid()) + ".png");
    plot_losses(rows, png.string(), "test");
    const cv::Mat img = cv::imread(png.string());
    fs::remove(png);
    ASSERT_FALSE(img.empty());
    // the plot's frame: 900 x 520, plot area x in [70, 880], y in [40, 470], max step 33
    auto x_of = [](double step) { return int(70 + 810 * step / 33.0); };
    auto boundary_rows = [&](int x) {
        int n = 0;
        for (int y = 45; y < 465; ++y) {
            bool hit = false;
            for (int dx = -1; dx <= 1; ++dx) hit |= img.at<cv::Vec3b>(y, x + dx) == cv::Vec3b(150, 150, 150);
            n += hit;
        }
        return n;
    };
    EXPECT_GT(boundary_rows(x_of(13)), 300);  // a vertical line at step 13
    EXPECT_LT(boundary_rows(x_of(23)), 20);   // and none at stage 2's first logged step
    // tick marks every 5 steps below the frame (black), none between them
    auto tick = [&](int x) { return img.at<cv::Vec3b>(473, x) == cv::Vec3b(0, 0, 0); };
    for (int s : {0, 5, 10, 30}) EXPECT_TRUE(tick(x_of(s)) || tick(x_of(s) + 1)) << s;
    EXPECT_FALSE(tick(x_of(7)));
}
