// test_policy: batched inference equals one-at-a-time, determinism, conditioning of every variant,
// preprocessing paths, un-normalisation, and every bad observation refused per request.
#include "bf16.h"
#include "forward.h"
#include "lit/image.h"
#include "lit/observation_files.h"
#include "lit/policy.h"
#include "lit/tokenizer.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>
#include <filesystem>
#include <random>
#include <thread>

namespace {

namespace fs = std::filesystem;

// a PNG's signature and IHDR chunk declaring width x height (8-bit RGB), and nothing after: no pixels
std::vector<uint8_t> png_header(uint32_t width, uint32_t height) {
    std::vector<uint8_t> b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R'};
    for (uint32_t v : {width, height})
        for (int shift = 24; shift >= 0; shift -= 8) b.push_back(uint8_t(v >> shift));
    b.insert(b.end(), {8, 2, 0, 0, 0, 0, 0, 0, 0});  // depth 8, RGB, then a CRC left zero
    return b;
}

const std::vector<std::string> vocab = {"<unk>", "pick", "up", "the", "red", "cube", "place", "it", "on", "plate"};

lit::ModelConfig tiny_config(lit::Conditioning cond = lit::Conditioning::lit,
                             lit::Coupling coupling = lit::Coupling::cross) {
    lit::ModelConfig c;
    c.d_model = 32, c.n_layers = 3, c.n_heads = 4, c.mlp_ratio = 2;
    c.image_size = 16, c.patch_size = 8, c.max_lang_tokens = 8;
    c.horizon = 4, c.n_latents = 6, c.interface_share = 2, c.n_goal_tokens = 2, c.flow_steps = 5;
    c.conditioning = cond, c.coupling = coupling;
    c.pose_decoder = c.uses_interface() ? lit::PoseDecoder::latent : lit::PoseDecoder::none;
    return c;
}

// an observation owning its image bytes.
struct OwnedObs {
    std::vector<std::vector<uint8_t>> bytes;
    lit::Observation obs;
};

std::vector<uint8_t> random_pixels(int w, int h, unsigned seed) {
    std::mt19937 rng(seed);
    std::vector<uint8_t> px(size_t(w) * h * 3);
    for (auto& p : px) p = uint8_t(rng());
    return px;
}

OwnedObs make_obs(unsigned seed, const std::string& instruction = "pick up the red cube", int side = 16) {
    OwnedObs o;
    o.bytes = {random_pixels(side, side, seed), random_pixels(side, side, seed + 100)};
    o.obs.images = {{"agentview", lit::ImageEncoding::raw_rgb8, side, side, o.bytes[0]},
                    {"wrist", lit::ImageEncoding::raw_rgb8, side, side, o.bytes[1]}};
    o.obs.instruction = instruction;
    o.obs.state = {0.1f * seed, -0.2f, 0.3f, 0.0f, 0.5f, -0.1f, 0.04f, -0.04f};
    o.obs.goal = std::vector<float>{0.2f, 0.1f, 0.9f, 0.0f, 0.0f, 0.3f, 0.02f, -0.02f};
    o.obs.seed = 1000 + seed;
    return o;
}

// rebinds the image spans after an OwnedObs was copied.
void rebind(OwnedObs& o) {
    for (size_t i = 0; i < o.obs.images.size() && i < o.bytes.size(); ++i) o.obs.images[i].bytes = o.bytes[i];
}

class PolicyTest : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("lit_policy_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    std::shared_ptr<const lit::Policy> policy_for(const lit::ModelConfig& c, uint64_t seed = 7) {
        const std::string p = (dir_ / ("p" + std::to_string(counter_++) + ".safetensors")).string();
        lit::write_random_checkpoint(p, c, vocab, seed);
        return lit::Policy::load(p);
    }

    fs::path dir_;
    int counter_ = 0;
};

void expect_same_chunk(const lit::ActionChunk& a, const lit::ActionChunk& b, float tol) {
    ASSERT_TRUE(a.ok()) << a.error;
    ASSERT_TRUE(b.ok()) << b.error;
    ASSERT_EQ(a.actions.size(), b.actions.size());
    for (size_t i = 0; i < a.actions.size(); ++i) ASSERT_NEAR(a.actions[i], b.actions[i], tol) << "action " << i;
    ASSERT_EQ(a.goal_pose.size(), b.goal_pose.size());
    for (size_t i = 0; i < a.goal_pose.size(); ++i) ASSERT_NEAR(a.goal_pose[i], b.goal_pose[i], tol);
}

std::vector<std::pair<lit::Conditioning, lit::Coupling>> all_variants() {
    std::vector<std::pair<lit::Conditioning, lit::Coupling>> v;
    for (auto cond : {lit::Conditioning::baseline, lit::Conditioning::stage1, lit::Conditioning::language_state,
                      lit::Conditioning::lit, lit::Conditioning::lit_direct_visual})
        for (auto coupling : {lit::Coupling::cross, lit::Coupling::joint}) v.emplace_back(cond, coupling);
    return v;
}

TEST_F(PolicyTest, BatchEqualsOneAtATimeForEveryVariant) {
    const char* instructions[] = {"pick up the red cube", "cube", "place it on the plate please now",
                                  "pick the plate", "red red red red red red red red red red"};  // last is truncated
    for (auto [cond, coupling] : all_variants()) {
        SCOPED_TRACE(lit::to_string(cond) + "/" + lit::to_string(coupling));
        auto policy = policy_for(tiny_config(cond, coupling));
        std::vector<OwnedObs> owned;
        for (unsigned i = 0; i < 5; ++i) owned.push_back(make_obs(i, instructions[i]));
        std::vector<lit::Observation> batch;
        for (auto& o : owned) rebind(o), batch.push_back(o.obs);
        const auto batched = policy->infer(batch);
        ASSERT_EQ(batched.size(), 5u);
        for (size_t i = 0; i < batch.size(); ++i) {
            expect_same_chunk(batched[i], policy->infer(batch[i]), 1e-5f);
            EXPECT_EQ(batched[i].horizon, 4);
            EXPECT_EQ(batched[i].action_dim, 7);
        }
        // different observations give different chunks (the batch is not one request repeated)
        EXPECT_NE(batched[0].actions, batched[1].actions);
    }
}

TEST_F(PolicyTest, Bf16ChunksStayCloseToFp32) {
    if (const std::string why = lit::bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    for (auto [cond, coupling] : {std::pair{lit::Conditioning::lit, lit::Coupling::cross},
                                  std::pair{lit::Conditioning::baseline, lit::Coupling::joint}}) {
        SCOPED_TRACE(lit::to_string(cond) + "/" + lit::to_string(coupling));
        const std::string path = (dir_ / ("bf16_" + lit::to_string(cond) + ".safetensors")).string();
        lit::write_random_checkpoint(path, tiny_config(cond, coupling), vocab, 7);
        const auto fp32 = lit::Policy::load(path);
        const auto bf16 = lit::Policy::load(path, {}, lit::CheckpointStorage::mapped, lit::Precision::bf16);
        EXPECT_EQ(bf16->precision(), lit::Precision::bf16);
        std::vector<OwnedObs> owned;
        for (unsigned i = 0; i < 16; ++i) owned.push_back(make_obs(i));
        std::vector<lit::Observation> batch;
        for (auto& o : owned) rebind(o), batch.push_back(o.obs);
        const auto a = fp32->infer(batch), b = bf16->infer(batch);
        double max_diff = 0, sum = 0, scale = 0;
        size_t count = 0;
        for (size_t r = 0; r < batch.size(); ++r) {
            ASSERT_TRUE(b[r].ok()) << b[r].error;
            for (size_t i = 0; i < a[r].actions.size(); ++i) {
                const double d = std::abs(double(a[r].actions[i]) - b[r].actions[i]);
                max_diff = std::max(max_diff, d), sum += d, scale += std::abs(a[r].actions[i]), ++count;
            }
        }
        std::printf("bf16 vs fp32, %s: max |diff| %.4f, mean %.5f, mean |a| %.3f\n", lit::to_string(cond).c_str(),
                    max_diff, sum / count, scale / count);
        EXPECT_GT(max_diff, 0.0);  // the products really ran in bf16
        EXPECT_LT(max_diff, 0.05);
        EXPECT_LT(sum / count, 0.01 * scale / count);  // on average within 1% of the actions' size
    }
}

TEST(Precision, NamesParseAndABadOneIsNamed) {
    EXPECT_EQ(lit::parse_precision("bf16"), lit::Precision::bf16);
    EXPECT_EQ(lit::to_string(lit::parse_precision("fp32")), "fp32");
    try {
        lit::parse_precision("fp16");
        FAIL() << "fp16 accepted";
    } catch (const lit::Error& e) {
        EXPECT_NE(std::string(e.what()).find("fp32, bf16"), std::string::npos) << e.what();
    }
}

TEST_F(PolicyTest, SeedDeterminesTheChunk) {
    auto policy = policy_for(tiny_config());
    auto o = make_obs(1);
    const auto a = policy->infer(o.obs), b = policy->infer(o.obs);
    EXPECT_EQ(a.actions, b.actions);  // bit-identical for the same seed
    o.obs.seed += 1;
    const auto c = policy->infer(o.obs);
    EXPECT_NE(a.actions, c.actions);
    EXPECT_EQ(a.goal_pose, c.goal_pose);  // the pose decoder does not depend on the noise
}

TEST_F(PolicyTest, UnknownWordsAreReportedPerRequestAndReadAsUnk) {
    auto policy = policy_for(tiny_config());
    auto known = make_obs(1, "pick up the red cube"), odd = make_obs(1, "grab up the red kiwi"),
         unk = make_obs(1, "<unk> up the red <unk>");
    const std::vector<lit::Observation> batch = {known.obs, odd.obs};
    const auto r = policy->infer(batch);
    EXPECT_TRUE(r[0].unknown_words.empty());
    EXPECT_EQ(r[1].unknown_words, (std::vector<std::string>{"grab", "kiwi"}));
    // the unknown words were read as <unk>: the same chunk as an instruction that spells them so ("unk" is not
    // a vocabulary word either, and "<", ">" split words off, so both read as id 0), in the same batch shape
    const std::vector<lit::Observation> spelled = {known.obs, unk.obs};
    EXPECT_EQ(r[1].actions, policy->infer(spelled)[1].actions);
}

TEST_F(PolicyTest, ConcurrentCallersGetTheSequentialResults) {
    auto policy = policy_for(tiny_config());
    std::vector<OwnedObs> owned;
    for (unsigned i = 0; i < 8; ++i) owned.push_back(make_obs(i));
    std::vector<lit::ActionChunk> want, got(8);
    for (auto& o : owned) rebind(o), want.push_back(policy->infer(o.obs));
    std::vector<std::thread> threads;
    for (int i = 0; i < 8; ++i) threads.emplace_back([&, i] { got[i] = policy->infer(owned[i].obs); });
    for (auto& t : threads) t.join();
    for (int i = 0; i < 8; ++i) expect_same_chunk(got[i], want[i], 0.0f);
}

// prepare() on other threads, then one batched infer() of the prepared inputs: the chunks infer(observations)
// gives, the observations' bytes no longer needed; a refused one keeps its error, another policy's is refused.
TEST_F(PolicyTest, PreparedOnOtherThreadsEqualsInferAndNeedsNoBytes) {
    auto policy = policy_for(tiny_config()), other = policy_for(tiny_config(), 8);
    std::vector<OwnedObs> owned;
    for (unsigned i = 0; i < 4; ++i) owned.push_back(make_obs(i, i == 2 ? "grab the kiwi" : "pick up the red cube"));
    for (auto& o : owned) rebind(o);
    owned[1].obs.state.pop_back();  // refused when prepared
    std::vector<lit::Observation> observations;
    for (auto& o : owned) observations.push_back(o.obs);
    const auto want = policy->infer(observations);

    std::vector<lit::PreparedObservation> prepared(5);
    std::vector<std::thread> threads;
    for (int i = 0; i < 4; ++i) threads.emplace_back([&, i] { prepared[i] = policy->prepare(owned[i].obs); });
    threads.emplace_back([&] { prepared[4] = other->prepare(owned[0].obs); });
    for (auto& t : threads) t.join();
    for (auto& o : owned)
        for (auto& b : o.bytes) std::fill(b.begin(), b.end(), uint8_t(0));  // the bytes are gone
    EXPECT_TRUE(prepared[0].ok());
    EXPECT_FALSE(prepared[1].ok());
    EXPECT_NE(prepared[1].result.error.find("state has 7 values"), std::string::npos) << prepared[1].result.error;

    const auto got = policy->infer(std::span(prepared));
    ASSERT_EQ(got.size(), 5u);
    for (int i : {0, 2, 3}) expect_same_chunk(got[i], want[i], 0.0f);
    EXPECT_EQ(got[2].unknown_words, (std::vector<std::string>{"grab", "kiwi"}));
    EXPECT_EQ(got[1].status, lit::Status::invalid_argument);
    EXPECT_EQ(got[1].error, want[1].error);
    EXPECT_EQ(got[4].status, lit::Status::internal);
    EXPECT_NE(got[4].error.find("another policy"), std::string::npos) << got[4].error;
    // consumed: the same prepared inputs do not run twice
    for (const auto& p : prepared) EXPECT_FALSE(p.ok());
}

// the roofline's accounting (bench_engine BM_Parts): the part clocks cover a pass once, attention apart from the
// part it runs in, and turning them on does not change the chunks; the per-part FLOPs add up to the request's.
TEST_F(PolicyTest, PartTimesCoverThePassOnceAndChangeNothing) {
    lit::ModelConfig c = tiny_config();
    c.vocab_size = int(vocab.size());
    const std::string p = (dir_ / "parts.safetensors").string();
    lit::write_random_checkpoint(p, c, vocab, 5);
    const auto ck = lit::Checkpoint::open(p);
    const lit::Model model(c, ck);
    std::vector<lit::Prepared> batch(3);
    for (int b = 0; b < 3; ++b) {
        batch[b].tokens.assign(4, 1);
        batch[b].state.assign(8, 0.1f * b);
        batch[b].patches = lit::RowMat::Random(c.visual_tokens(), c.patch_dim());
        batch[b].noise = lit::RowMat::Random(c.horizon, c.action_dim);
    }
    lit::Workspace plain, timed;
    lit::PartTimes times;
    timed.times = &times;
    model.encode(batch, plain);
    const lit::RowMat want = model.sample(batch, plain);
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < 20; ++i) {
        model.encode(batch, timed);
        EXPECT_EQ(lit::RowMat(model.sample(batch, timed)), want);
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double sum = 0;
    for (size_t part = 0; part < size_t(lit::Part::count); ++part) {
        EXPECT_GT(times.seconds[part], 0.0) << "part " << part;
        sum += times.seconds[part];
    }
    EXPECT_LE(sum, wall);        // nothing counted twice
    EXPECT_GE(sum, 0.5 * wall);  // and the pass is covered: only the calls between the parts are outside
    const lit::PartFlops flops = model.flops_per_part(4);
    EXPECT_DOUBLE_EQ(flops.total(), model.flops_per_request(4));
    for (double f : flops.flops) EXPECT_GT(f, 0.0);
}

// the rows of C_l for each variant, and what they are made of.
TEST_F(PolicyTest, ConditioningShapeOfEveryVariant) {
    for (auto [cond, coupling] : all_variants()) {
        SCOPED_TRACE(lit::to_string(cond));
        lit::ModelConfig c = tiny_config(cond, coupling);
        c.vocab_size = int(vocab.size());
        const std::string p = (dir_ / "c.safetensors").string();
        lit::write_random_checkpoint(p, c, vocab, 3);
        const auto ck = lit::Checkpoint::open(p);
        const lit::Model model(c, ck);
        lit::Tokenizer tok(vocab);
        std::vector<lit::Prepared> batch(2);
        const int T[2] = {3, 5};
        for (int b = 0; b < 2; ++b) {
            batch[b].tokens.assign(T[b], 1);
            batch[b].state.assign(8, 0.1f * b);
            batch[b].goal.assign(8, 0.2f);
            batch[b].patches = lit::RowMat::Random(c.visual_tokens(), c.patch_dim());
            batch[b].noise = lit::RowMat::Random(c.horizon, c.action_dim);
        }
        lit::Workspace ws;
        model.encode(batch, ws);
        const int V = c.visual_tokens(), K = c.n_latents, G = c.n_goal_tokens;
        for (int b = 0; b < 2; ++b) {
            int want = 0;
            switch (cond) {
                case lit::Conditioning::baseline: want = T[b] + 1 + V; break;
                case lit::Conditioning::stage1: want = T[b] + 1 + G; break;
                case lit::Conditioning::language_state: want = T[b] + 1; break;
                case lit::Conditioning::lit: want = K; break;
                case lit::Conditioning::lit_direct_visual: want = K + V; break;
            }
            EXPECT_EQ(ws.cond_seg.length[b], want);
        }
        for (int l = 0; l < c.n_layers; ++l) {
            const lit::MatMap cl = model.conditioning(ws, l);
            EXPECT_EQ(cl.rows(), ws.cond_seg.total);
            EXPECT_EQ(cl.cols(), c.d_model);
            const int off = ws.cond_seg.offset[1];
            const lit::MatMap sem = ws.h_sem[l].view(ws.sem.total, c.d_model);
            if (cond == lit::Conditioning::lit) {  // C_l = Z_l: latent rows only, and they differ per layer
                EXPECT_TRUE(cl.isApprox(ws.z_layers[l].view(ws.lat.total, c.d_model)));
            } else if (cond != lit::Conditioning::lit_direct_visual) {  // these start with H_l^sem
                EXPECT_TRUE(cl.middleRows(off, T[1] + 1).isApprox(sem.middleRows(ws.sem.offset[1], T[1] + 1)));
            }
            if (cond == lit::Conditioning::lit_direct_visual) {  // [Z_l; H_l^vis]
                const lit::MatMap vis = ws.h_vis[l].view(ws.vis.total, c.d_model);
                EXPECT_TRUE(cl.middleRows(off + K, V).isApprox(vis.middleRows(ws.vis.offset[1], V)));
            }
        }
    }
}

// image-free conditionings ignore pixels; every visual conditioning reacts to them.
TEST_F(PolicyTest, OnlyVisualVariantsSeeImages) {
    for (auto [cond, coupling] : all_variants()) {
        SCOPED_TRACE(lit::to_string(cond));
        auto policy = policy_for(tiny_config(cond, coupling));
        auto a = make_obs(1), b = make_obs(1);
        b.bytes[0] = random_pixels(16, 16, 999);
        rebind(a), rebind(b);
        const auto ra = policy->infer(a.obs), rb = policy->infer(b.obs);
        ASSERT_TRUE(ra.ok() && rb.ok());
        if (policy->config().uses_images())
            EXPECT_NE(ra.actions, rb.actions);
        else
            EXPECT_EQ(ra.actions, rb.actions);
    }
}

TEST_F(PolicyTest, Stage1FollowsTheGoal) {
    auto policy = policy_for(tiny_config(lit::Conditioning::stage1));
    auto a = make_obs(1), b = make_obs(1);
    rebind(a), rebind(b);
    (*b.obs.goal)[0] += 0.5f;
    EXPECT_NE(policy->infer(a.obs).actions, policy->infer(b.obs).actions);
}

TEST_F(PolicyTest, PngEqualsRawAndResizeMatchesOpenCv) {
    auto policy = policy_for(tiny_config());
    auto raw = make_obs(2);
    rebind(raw);
    const auto want = policy->infer(raw.obs);

    auto png = make_obs(2);
    for (int i = 0; i < 2; ++i) {  // lossless PNG of the same pixels (OpenCV writes BGR)
        cv::Mat rgb(16, 16, CV_8UC3, png.bytes[i].data()), bgr;
        cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
        std::vector<uint8_t> enc;
        cv::imencode(".png", bgr, enc);
        png.bytes[i] = enc;
        png.obs.images[i].encoding = lit::ImageEncoding::png;
    }
    rebind(png);
    expect_same_chunk(policy->infer(png.obs), want, 0.0f);

    // a 40x40 image is resized with INTER_AREA exactly as cv::resize would
    auto big = make_obs(3, "pick up the red cube", 40), small = make_obs(3);
    for (int i = 0; i < 2; ++i) {
        cv::Mat src(40, 40, CV_8UC3, big.bytes[i].data()), dst;
        cv::resize(src, dst, cv::Size(16, 16), 0, 0, cv::INTER_AREA);
        small.bytes[i].assign(dst.data, dst.data + 16 * 16 * 3);
    }
    rebind(big), rebind(small);
    expect_same_chunk(policy->infer(big.obs), policy->infer(small.obs), 0.0f);

    auto jpeg = make_obs(2);  // lossy, so only accepted, not compared
    for (int i = 0; i < 2; ++i) {
        cv::Mat rgb(16, 16, CV_8UC3, jpeg.bytes[i].data());
        std::vector<uint8_t> enc;
        cv::imencode(".jpg", rgb, enc);
        jpeg.bytes[i] = enc;
        jpeg.obs.images[i].encoding = lit::ImageEncoding::jpeg;
        jpeg.obs.images[i].width = jpeg.obs.images[i].height = 0;  // 0 = any size
    }
    rebind(jpeg);
    EXPECT_TRUE(policy->infer(jpeg.obs).ok());
}

TEST_F(PolicyTest, ActionsAndPoseAreUnNormalised) {
    lit::ModelConfig c = tiny_config();
    const std::string p = (dir_ / "n.safetensors").string(), q = (dir_ / "m.safetensors").string();
    lit::write_random_checkpoint(p, c, vocab, 5);
    lit::Normalization norm;  // non-identity statistics for every quantity
    norm.state_mean = {0.4f, -0.2f, 0.9f, 0.1f, -1.5f, 0.3f, 0.02f, -0.03f};
    norm.state_std = {0.1f, 0.2f, 0.05f, 2.0f, 0.7f, 1.3f, 0.01f, 0.02f};
    norm.action_mean = {1, 2, 3, 4, 5, 6, 7};
    norm.action_std = {0.5f, 2, 1, 1, 1, 1, 3};
    {  // same weights, other statistics
        const auto ck = lit::Checkpoint::open(p);
        std::vector<lit::TensorData> t;
        for (const auto& [n, v] : ck.tensors()) t.push_back({n, v.shape, {v.data, v.numel}});
        auto meta = ck.metadata();
        meta["normalization"] = lit::to_json(norm).dump();
        lit::write_checkpoint(q, t, meta);
    }
    auto identity = lit::Policy::load(p), scaled = lit::Policy::load(q);
    ASSERT_EQ(identity->normalization().state_std, std::vector<float>(8, 1.0f));  // write_random_checkpoint's identity
    auto o = make_obs(4);
    rebind(o);
    // the state the scaled policy normalises to the identity policy's input: x' = x * std + mean
    auto o2 = o;
    rebind(o2);
    for (int s = 0; s < 8; ++s) o2.obs.state[s] = o.obs.state[s] * norm.state_std[s] + norm.state_mean[s];
    const auto a = identity->infer(o.obs), b = scaled->infer(o2.obs);
    ASSERT_TRUE(a.ok() && b.ok());
    for (int h = 0; h < 4; ++h)
        for (int k = 0; k < 7; ++k)
            EXPECT_NEAR(b.actions[h * 7 + k], a.actions[h * 7 + k] * norm.action_std[k] + norm.action_mean[k], 1e-4);
    ASSERT_EQ(a.goal_pose.size(), 8u);
    // the decoded terminal pose g is in state units: g = g_n * state_std + state_mean
    for (int s = 0; s < 8; ++s) EXPECT_NEAR(b.goal_pose[s], a.goal_pose[s] * norm.state_std[s] + norm.state_mean[s], 1e-4);
}

TEST_F(PolicyTest, NoPoseDecoderNoGoalPose) {
    lit::ModelConfig c = tiny_config();
    c.pose_decoder = lit::PoseDecoder::none;
    auto o = make_obs(1);
    rebind(o);
    const auto r = policy_for(c)->infer(o.obs);
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r.goal_pose.empty());
}

// each bad observation gets its own clear error, and the good ones in the same batch are unaffected.
TEST_F(PolicyTest, BadObservationsAreRefusedPerRequest) {
    auto policy = policy_for(tiny_config());
    auto stage1 = policy_for(tiny_config(lit::Conditioning::stage1));
    std::vector<std::pair<std::string, std::function<void(OwnedObs&)>>> cases = {
        {"camera 'wrist' is missing", [](OwnedObs& o) { o.obs.images.pop_back(); }},
        {"unknown camera 'top' (the model's cameras: agentview, wrist)",
         [](OwnedObs& o) { o.obs.images.push_back({"top", lit::ImageEncoding::raw_rgb8, 16, 16, o.bytes[0]}); }},
        {"given twice", [](OwnedObs& o) { o.obs.images[1].camera = "agentview"; }},
        {"state has 7 values, expected 8", [](OwnedObs& o) { o.obs.state.pop_back(); }},
        {"state[2] is not finite", [](OwnedObs& o) { o.obs.state[2] = std::nanf(""); }},
        // finite, but far beyond anything the checkpoint's statistics describe (identity here: mean 0, std 1):
        // 3e38 overflowed inside the network and came back as NaN actions, 1e30 as a saturated chunk
        {"state[2] = 3e+38 is 3e+38 standard deviations from the checkpoint's mean",
         [](OwnedObs& o) { o.obs.state[2] = 3e38f; }},
        {"state[5] = -1e+30", [](OwnedObs& o) { o.obs.state[5] = -1e30f; }},
        {"state[0] = 20000", [](OwnedObs& o) { o.obs.state[0] = 2e4f; }},
        {"instruction is empty", [](OwnedObs& o) { o.obs.instruction = ""; }},
        {"instruction is empty", [](OwnedObs& o) { o.obs.instruction = " ?! "; }},
        {"needs 768 bytes, got 767", [](OwnedObs& o) { o.bytes[0].pop_back(); }},
        {"needs its width and height", [](OwnedObs& o) { o.obs.images[0].width = 0; }},
        {"out of range", [](OwnedObs& o) { o.obs.images[0].width = 100000; }},
        {"not a PNG image", [](OwnedObs& o) { o.obs.images[0].encoding = lit::ImageEncoding::png; }},
        {"not a JPEG image", [](OwnedObs& o) { o.obs.images[0].encoding = lit::ImageEncoding::jpeg; }},
        // fuzz_image crash: "\x89PNG" without the rest of the signature, a DICOM header at byte 128;
        // cv::imdecode handed it to GDCM, whose assertion aborted the process
        {"not a PNG image",
         [](OwnedObs& o) {
             const std::string hex =
                 "89504e470000000000000000008b00000000000000000000000000000000000000000000000000000000000000000000"
                 "0000000000000000000000000000000000000000ffffffffffffffffffffffffffffffffffffffffffffffffff000000"
                 "00000000000000800000000000000000000000000000000000000000000000004449434d0000000044544544f51a0a2f"
                 "0d0042";
             o.bytes[0].clear();
             for (size_t i = 0; i < hex.size(); i += 2) o.bytes[0].push_back(uint8_t(std::stoi(hex.substr(i, 2), nullptr, 16)));
             o.obs.images[0].encoding = lit::ImageEncoding::png;
             o.obs.images[0].width = o.obs.images[0].height = 0;
         }},
        {"cannot read the PNG header's image size",
         [](OwnedObs& o) {
             o.bytes[0] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 1, 2, 3};
             o.obs.images[0].encoding = lit::ImageEncoding::png;
         }},
        {"cannot decode PNG",  // a readable 16x16 header, then no image data
         [](OwnedObs& o) {
             o.bytes[0] = png_header(16, 16);
             o.obs.images[0].encoding = lit::ImageEncoding::png;
         }},
        // a decompression bomb: 20000x20000 pixels (1.2 GB decoded) declared in a few bytes; refused on the
        // header, never decoded (a 1.1 MB file of this size took 2.4 GB and 16 s before)
        {"declares 20000x20000 pixels, over the engine's limit of 4096 a side",
         [](OwnedObs& o) {
             o.bytes[0] = png_header(20000, 20000);
             o.obs.images[0].encoding = lit::ImageEncoding::png;
             o.obs.images[0].width = o.obs.images[0].height = 0;
         }},
        {"declared 16x16 but the image is 20x20",
         [](OwnedObs& o) {
             cv::Mat m(20, 20, CV_8UC3, cv::Scalar(1, 2, 3));
             cv::imencode(".png", m, o.bytes[0]);
             o.obs.images[0].encoding = lit::ImageEncoding::png;
         }},
        {"expected an 8-bit 3-channel colour image, got 1 channels",
         [](OwnedObs& o) {
             cv::Mat m(16, 16, CV_8UC1, cv::Scalar(7));
             cv::imencode(".png", m, o.bytes[0]);
             o.obs.images[0].encoding = lit::ImageEncoding::png;
         }},
    };
    for (auto& [needle, breakit] : cases) {
        SCOPED_TRACE(needle);
        std::vector<OwnedObs> owned = {make_obs(1), make_obs(2), make_obs(3)};
        breakit(owned[1]);
        std::vector<lit::Observation> batch;
        for (auto& o : owned) rebind(o), batch.push_back(o.obs);
        const auto results = policy->infer(batch);
        EXPECT_EQ(results[1].status, lit::Status::invalid_argument);
        EXPECT_NE(results[1].error.find(needle), std::string::npos) << results[1].error;
        EXPECT_TRUE(results[1].actions.empty());
        EXPECT_EQ(policy->check(batch[1]), results[1].error);
        expect_same_chunk(results[0], policy->infer(batch[0]), 1e-5f);
        expect_same_chunk(results[2], policy->infer(batch[2]), 1e-5f);
        EXPECT_TRUE(policy->check(batch[0]).empty());
    }
    auto o = make_obs(1);
    rebind(o);
    o.obs.goal.reset();
    const auto r = stage1->infer(o.obs);
    EXPECT_EQ(r.status, lit::Status::invalid_argument);
    EXPECT_NE(r.error.find("needs a goal pose"), std::string::npos);
    o.obs.goal = std::vector<float>(8, 0.0f);
    (*o.obs.goal)[7] = 1e38f;
    EXPECT_NE(stage1->check(o.obs).find("goal[7] = 1e+38"), std::string::npos) << stage1->check(o.obs);
}

// the state bound is in the checkpoint's units: lit::max_state_deviations of its standard deviations around its
// mean, so a state just inside is served (finite) and one just outside is refused
TEST_F(PolicyTest, StateBoundFollowsTheCheckpointsStatistics) {
    const std::string p = (dir_ / "n.safetensors").string(), q = (dir_ / "m.safetensors").string();
    lit::write_random_checkpoint(p, tiny_config(), vocab, 5);
    lit::Normalization norm;
    norm.state_mean = std::vector<float>(8, 100.0f);
    norm.state_std = std::vector<float>(8, 0.01f);
    norm.action_mean = std::vector<float>(7, 0.0f);
    norm.action_std = std::vector<float>(7, 1.0f);
    {
        const auto ck = lit::Checkpoint::open(p);
        std::vector<lit::TensorData> t;
        for (const auto& [n, v] : ck.tensors()) t.push_back({n, v.shape, {v.data, v.numel}});
        auto meta = ck.metadata();
        meta["normalization"] = lit::to_json(norm).dump();
        lit::write_checkpoint(q, t, meta);
    }
    const auto policy = lit::Policy::load(q);
    auto o = make_obs(2);
    rebind(o);
    const float reach = lit::max_state_deviations * 0.01f;  // in state units
    o.obs.state.assign(8, 100.0f);
    o.obs.state[3] = 100.0f + 0.99f * reach;
    const auto inside = policy->infer(o.obs);
    ASSERT_TRUE(inside.ok()) << inside.error;
    for (float a : inside.actions) ASSERT_TRUE(std::isfinite(a));
    o.obs.state[3] = 100.0f - 1.5f * reach;
    const std::string outside = policy->check(o.obs);
    EXPECT_NE(outside.find("state[3] = -50 is 15000 standard deviations"), std::string::npos) << outside;
    EXPECT_NE(outside.find("mean 100, std 0.01"), std::string::npos) << outside;
}

// the sizes OpenCV's encoders wrote, read back from the headers alone; cut-short and foreign bytes give none
// the attention read-out (paper Fig. 4) for every variant that reads images: each stage's weights are softmax
// rows, the composed map is the product of the two stages computed here from them, and the pass's chunk is infer's.
TEST_F(PolicyTest, AttentionReadOutComposesTheTwoStages) {
    using Row = lit::AttentionReadout::Row;
    for (auto [cond, coupling] : all_variants()) {
        SCOPED_TRACE(lit::to_string(cond) + "/" + lit::to_string(coupling));
        const lit::ModelConfig c = tiny_config(cond, coupling);
        auto policy = policy_for(c);
        OwnedObs o = make_obs(3);
        if (!c.uses_images()) {
            EXPECT_THROW(policy->attention(o.obs), lit::Error);
            continue;
        }
        const lit::AttentionReadout r = policy->attention(o.obs);
        expect_same_chunk(r.chunk, policy->infer(o.obs), 0.0f);
        const int H = c.horizon, V = c.visual_tokens(), K = c.uses_interface() ? c.n_latents : 0;
        const int T = 5;  // "pick up the red cube"
        const int C = (cond == lit::Conditioning::baseline ? T + 1 + V : 0) + (c.uses_interface() ? K : 0) +
                      (cond == lit::Conditioning::lit_direct_visual ? V : 0);
        ASSERT_EQ(int(r.condition_rows.size()), C);
        ASSERT_EQ(r.visual_tokens, V);
        ASSERT_EQ(int(r.action_to_condition.size()), c.n_layers);
        ASSERT_EQ(int(r.latent_to_visual.size()), K > 0 ? c.n_layers : 0);
        // reference: per layer, the mean action row over C_l, a latent's share spread by its latent -> visual row
        std::vector<double> want(V, 0.0);
        double mass = 0;
        for (int l = 0; l < c.n_layers; ++l) {
            const auto& act = r.action_to_condition[size_t(l)];
            ASSERT_EQ(int(act.size()), H * C);
            double joint_share = 0;  // joint coupling: the rest of each row went to the action tokens
            for (int h = 0; h < H; ++h) {
                double row = 0;
                for (int j = 0; j < C; ++j) row += act[size_t(h * C + j)];
                if (coupling == lit::Coupling::cross) EXPECT_NEAR(row, 1.0, 1e-5);
                else EXPECT_LT(row, 1.0);
                joint_share += row / H;
            }
            if (K > 0)
                for (int k = 0; k < K; ++k) {
                    double row = 0;
                    for (int v = 0; v < V; ++v) row += r.latent_to_visual[size_t(l)][size_t(k * V + v)];
                    EXPECT_NEAR(row, 1.0, 1e-5);
                }
            for (int j = 0, k = 0, v = 0; j < C; ++j) {
                double p = 0;
                for (int h = 0; h < H; ++h) p += act[size_t(h * C + j)] / H;
                if (r.condition_rows[size_t(j)] == Row::latent) {
                    for (int u = 0; u < V; ++u) want[size_t(u)] += p * r.latent_to_visual[size_t(l)][size_t(k * V + u)];
                    mass += p / c.n_layers, ++k;
                } else if (r.condition_rows[size_t(j)] == Row::visual) {
                    want[size_t(v++)] += p;
                    mass += p / c.n_layers;
                }
            }
            if (cond == lit::Conditioning::lit && coupling == lit::Coupling::cross) EXPECT_NEAR(joint_share, 1.0, 1e-5);
        }
        double total = 0;
        for (double w : want) total += w;
        ASSERT_EQ(int(r.visual.size()), V);
        double sum = 0;
        for (int v = 0; v < V; ++v) {
            EXPECT_NEAR(r.visual[size_t(v)], want[size_t(v)] / total, 1e-5) << "visual token " << v;
            sum += r.visual[size_t(v)];
        }
        EXPECT_NEAR(sum, 1.0, 1e-5);
        EXPECT_NEAR(r.visual_mass, mass, 1e-5);
        // LIT's expert reaches the image only through the latents: all of its attention, with cross coupling
        if (cond == lit::Conditioning::lit && coupling == lit::Coupling::cross) EXPECT_NEAR(r.visual_mass, 1.0, 1e-5);
        if (cond == lit::Conditioning::baseline) EXPECT_LT(r.visual_mass, 1.0);
        // the map depends on what the cameras show
        OwnedObs other = make_obs(4);
        other.obs.seed = o.obs.seed, other.obs.state = o.obs.state;
        EXPECT_NE(policy->attention(other.obs).visual, r.visual);
    }
    // a bad observation is refused as infer refuses it
    auto policy = policy_for(tiny_config());
    OwnedObs bad = make_obs(1);
    bad.obs.state.pop_back();
    EXPECT_THROW(policy->attention(bad.obs), lit::Error);
}

TEST(EncodedImageSize, ReadsPngAndJpegHeadersWithoutDecoding) {
    const cv::Mat m(23, 37, CV_8UC3, cv::Scalar(10, 200, 30));
    for (const auto& [ext, params] : std::vector<std::pair<std::string, std::vector<int>>>{
             {".png", {}}, {".jpg", {}}, {".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1}}}) {
        std::vector<uint8_t> bytes;
        ASSERT_TRUE(cv::imencode(ext, m, bytes, params));
        const auto size = lit::encoded_image_size(bytes);
        ASSERT_TRUE(size) << ext;
        EXPECT_EQ(size->width, 37) << ext;
        EXPECT_EQ(size->height, 23) << ext;
        const std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + 20);  // before any size
        EXPECT_FALSE(lit::encoded_image_size(cut)) << ext;
    }
    const auto bomb = png_header(20000, 30000);
    ASSERT_TRUE(lit::encoded_image_size(bomb));
    EXPECT_EQ(lit::encoded_image_size(bomb)->height, 30000);
    EXPECT_FALSE(lit::encoded_image_size(std::vector<uint8_t>{'G', 'I', 'F', '8', '9', 'a', 1, 0, 1, 0}));
    EXPECT_FALSE(lit::encoded_image_size(std::vector<uint8_t>{}));
}

TEST(Tokenizer, LowerCasesSplitsTruncatesAndMapsUnknown) {
    lit::Tokenizer tok(vocab);
    EXPECT_EQ(tok.encode("Pick UP the red-cube!", 10), (std::vector<int>{1, 2, 3, 4, 5}));
    EXPECT_EQ(tok.encode("pick the banana", 10), (std::vector<int>{1, 3, 0}));
    std::vector<std::string> unknown;
    EXPECT_EQ(tok.encode("grab the banana, the BANANA and a kiwi", 7, &unknown), (std::vector<int>{0, 3, 0, 3, 0, 0, 0}));
    EXPECT_EQ(unknown, (std::vector<std::string>{"grab", "banana", "and", "a"}));  // distinct, of the kept words
    EXPECT_EQ(tok.encode("pick up the red cube", 2), (std::vector<int>{1, 2}));
    EXPECT_TRUE(tok.encode("  ,; ", 10).empty());
    EXPECT_THROW(lit::Tokenizer({"pick"}), lit::Error);
    EXPECT_THROW(lit::Tokenizer({"<unk>", "Two words"}), lit::Error);
}

TEST(ToolInputs, StateNumbersAreParsedWithTheFlagInTheError) {
    EXPECT_EQ(lit::tools::parse_floats("0.5,-2,3e-2"), (std::vector<float>{0.5f, -2.0f, 0.03f}));
    for (const std::string bad : {"0.1,x,0.3", "0.1,,0.3", "1.5abc", "nan?"}) {
        try {
            lit::tools::parse_floats(bad, "--goal");
            ADD_FAILURE() << bad << " was accepted";
        } catch (const lit::Error& e) {
            EXPECT_NE(std::string(e.what()).find("--goal: '"), std::string::npos) << e.what();
            EXPECT_NE(std::string(e.what()).find("is not a number"), std::string::npos) << e.what();
        }
    }
}

}  // namespace
