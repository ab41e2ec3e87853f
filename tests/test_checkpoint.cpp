// test_checkpoint: safetensors round trip, and every malformed file refused with an error naming the problem.
#include "lit/checkpoint.h"
#include "lit/policy.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class CheckpointTest : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("lit_ckpt_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    // a safetensors file written byte by byte here, independent of lit::write_checkpoint; the header is
    // space-padded so the data starts 8-byte aligned, as safetensors writers do, unless pad is false.
    std::string raw_file(const std::string& name, std::string header, const std::string& data,
                         int64_t declared_len = -1, bool pad = true) const {
        const std::string p = path(name);
        if (pad) header.append((8 - (8 + header.size()) % 8) % 8, ' ');
        std::ofstream out(p, std::ios::binary);
        const uint64_t len = declared_len < 0 ? header.size() : uint64_t(declared_len);
        for (int i = 0; i < 8; ++i) out.put(char(len >> (8 * i)));
        out << header << data;
        return p;
    }

    static std::string floats(std::initializer_list<float> v) {
        std::string s(v.size() * 4, '\0');
        std::memcpy(s.data(), std::data(v), s.size());
        return s;
    }

    fs::path dir_;
};

// expects that opening (or loading as a policy) fails with a message containing `needle`.
void expect_refused(const std::function<void()>& open, const std::string& needle) {
    try {
        open();
        FAIL() << "expected an error containing '" << needle << "'";
    } catch (const lit::Error& e) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << "message: " << e.what();
    }
}

TEST_F(CheckpointTest, RoundTripKeepsValuesShapesAndMetadata) {
    const std::vector<float> a = {1.5f, -2.0f, 3.25f, 0.0f, 7.0f, -0.125f}, b = {42.0f};
    lit::write_checkpoint(path("x.safetensors"), {{"a", {2, 3}, a}, {"b", {1}, b}}, {{"k", "v"}});
    const auto ck = lit::Checkpoint::open(path("x.safetensors"));
    ASSERT_EQ(ck.tensors().size(), 2u);
    EXPECT_EQ(ck.tensor("a").shape, (std::vector<int64_t>{2, 3}));
    EXPECT_EQ(std::vector<float>(ck.tensor("a").data, ck.tensor("a").data + 6), a);
    EXPECT_EQ(ck.tensor("b").data[0], 42.0f);
    EXPECT_EQ(ck.metadata().at("k"), "v");
    EXPECT_EQ(reinterpret_cast<uintptr_t>(ck.tensor("a").data) % 8, 0u);  // data starts 8-byte aligned
    EXPECT_FALSE(fs::exists(path("x.safetensors.tmp")));                   // written atomically
}

TEST_F(CheckpointTest, ACopiedCheckpointIsImmuneToItsFileBeingRewrittenInPlace) {
    const std::vector<float> a = {1.0f, 2.0f, 3.0f, 4.0f};
    lit::write_checkpoint(path("x.safetensors"), {{"a", {4}, a}}, {});
    const std::string version = lit::content_hash(path("x.safetensors"));
    const auto mapped = lit::Checkpoint::open(path("x.safetensors"), {}, lit::CheckpointStorage::mapped);
    const auto copied = lit::Checkpoint::open(path("x.safetensors"), {}, lit::CheckpointStorage::copied);
    EXPECT_EQ(lit::content_hash_of(copied.bytes()), version);  // what a server's version is computed from
    EXPECT_EQ(std::vector<float>(copied.tensor("a").data, copied.tensor("a").data + 4), a);
    EXPECT_EQ(std::vector<float>(mapped.tensor("a").data, mapped.tensor("a").data + 4), a);
    // overwrite the tensor's bytes in place (same inode, as `cp` over a file does, without the truncation that
    // would fault the mapping with SIGBUS)
    const auto offset = std::streamoff(fs::file_size(path("x.safetensors")) - 4 * sizeof(float));  // "a" ends the file
    {
        std::fstream f(path("x.safetensors"), std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(offset);
        const std::string zeros = floats({0.0f, 0.0f, 0.0f, 0.0f});
        f.write(zeros.data(), std::streamsize(zeros.size()));
    }
    EXPECT_EQ(std::vector<float>(copied.tensor("a").data, copied.tensor("a").data + 4), a);  // unchanged
    EXPECT_EQ(lit::content_hash_of(copied.bytes()), version);  // still the version it serves
    EXPECT_NE(lit::content_hash(path("x.safetensors")), version);  // the file's hash moved on
    EXPECT_EQ(mapped.tensor("a").data[0], 0.0f);  // Linux: a private mapping shows the file's new bytes
}

TEST_F(CheckpointTest, ReadsAHandWrittenFile) {
    const auto p = raw_file("h.safetensors",
                            R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"__metadata__":{"m":"1"}})",
                            floats({3.0f, 4.0f}));
    const auto ck = lit::Checkpoint::open(p);
    EXPECT_EQ(ck.tensor("w").data[1], 4.0f);
    EXPECT_EQ(ck.metadata().at("m"), "1");
}

TEST_F(CheckpointTest, RefusesMalformedFiles) {
    const std::string two = floats({1.0f, 2.0f});
    auto open = [](const std::string& p) { return [p] { lit::Checkpoint::open(p); }; };
    expect_refused(open(path("missing.safetensors")), "cannot open");
    {
        std::ofstream(path("short")) << "abc";
        expect_refused(open(path("short")), "truncated");
    }
    expect_refused(open(raw_file("len", R"({})", "", 4096)), "truncated");
    expect_refused(open(raw_file("json", R"({"w": {"dtype": )", "")), "not valid JSON");
    // the safetensors spec: the header begins with '{'; anything else is named by its own magic where known
    expect_refused(open(raw_file("arr", R"([1,2])", "")), "not a safetensors file");
    {
        std::ofstream(path("image.png"), std::ios::binary) << std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16);
        expect_refused(open(path("image.png")), "not a safetensors file (looks like PNG)");
        std::ofstream(path("data.hdf5"), std::ios::binary) << std::string("\x89HDF\r\n\x1a\n\0\0\0\0\0\0\0\0", 16);
        expect_refused(open(path("data.hdf5")), "(looks like HDF5)");
    }
    expect_refused(open(raw_file("range", R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,16]}})", two)),
                   "out of range");
    expect_refused(open(raw_file("span", R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", two)),
                   "shape needs 12");
    expect_refused(open(raw_file("overlap",
                                 R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                                 R"("b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                                 two)),
                   "overlap");
    expect_refused(open(raw_file("dtype", R"({"w":{"dtype":"F16","shape":[4],"data_offsets":[0,8]}})", two)),
                   "unsupported dtype F16");
    expect_refused(open(raw_file("fields", R"({"w":{"dtype":"F32","shape":[2]}})", two)), "data_offsets");
    expect_refused(open(raw_file("neg", R"({"w":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", two)),
                   "negative");
    expect_refused(open(raw_file("nan", R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})",
                                 floats({1.0f, std::nanf("")}))),
                   "NaN or infinite value at index 1");
    expect_refused(open(raw_file("inf", R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})",
                                 floats({INFINITY, 1.0f}))),
                   "NaN or infinite");
    expect_refused(open(raw_file("align", R"({"w":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}} )", std::string(4, '\0'),
                                 -1, false)),
                   "not 4-byte aligned");
    expect_refused(open(raw_file("meta", R"({"__metadata__":{"k":1}})", "")), "not a string");
}

TEST_F(CheckpointTest, RefusesFilesOverTheLimitsBeforeMapping) {
    const std::vector<float> a(256, 1.0f);
    lit::write_checkpoint(path("big.safetensors"), {{"a", {256}, a}, {"b", {16}, {a.data(), 16}}}, {});
    lit::CheckpointLimits small_file;
    small_file.max_file_bytes = 512;
    expect_refused([&] { lit::Checkpoint::open(path("big.safetensors"), small_file); }, "over the limit of 512");
    lit::CheckpointLimits one_tensor;
    one_tensor.max_tensors = 1;
    expect_refused([&] { lit::Checkpoint::open(path("big.safetensors"), one_tensor); }, "over the limit of 1 tensors");
    EXPECT_NO_THROW(lit::Checkpoint::open(path("big.safetensors")));
}

// policy-level checks: a valid random checkpoint, rewritten with one thing broken.
class PolicyCheckpointTest : public CheckpointTest {
protected:
    void SetUp() override {
        CheckpointTest::SetUp();
        config_.d_model = 16, config_.n_layers = 2, config_.n_heads = 2, config_.image_size = 16;
        config_.n_latents = 4, config_.horizon = 3, config_.max_lang_tokens = 6;
        lit::write_random_checkpoint(path("good.safetensors"), config_, {"<unk>", "pick", "cube"}, 3);
    }

    // rewrites the good checkpoint after `edit` changed its tensors or metadata.
    std::string rewrite(const std::string& name,
                        const std::function<void(std::vector<lit::TensorData>&, std::map<std::string, std::string>&)>&
                            edit) {
        const auto ck = lit::Checkpoint::open(path("good.safetensors"));
        std::vector<lit::TensorData> tensors;
        for (const auto& [n, t] : ck.tensors()) tensors.push_back({n, t.shape, {t.data, t.numel}});
        auto meta = ck.metadata();
        edit(tensors, meta);
        lit::write_checkpoint(path(name), tensors, meta);
        return path(name);
    }

    lit::ModelConfig config_;
};

auto load = [](const std::string& p) { return [p] { lit::Policy::load(p); }; };

TEST_F(PolicyCheckpointTest, GoodCheckpointLoads) {
    auto policy = lit::Policy::load(path("good.safetensors"));
    EXPECT_EQ(policy->config().d_model, 16);
    EXPECT_EQ(policy->vocabulary().size(), 3u);
}

TEST_F(PolicyCheckpointTest, RefusesMissingMisShapedAndUnexpectedTensors) {
    expect_refused(load(rewrite("missing", [](auto& t, auto&) {
                       std::erase_if(t, [](const auto& x) { return x.name == "expert.layers.1.ca.kv.weight"; });
                   })),
                   "tensor 'expert.layers.1.ca.kv.weight' is missing");
    const std::vector<float> wrong(17 * 16, 0.5f);
    expect_refused(load(rewrite("shape",
                                [&](auto& t, auto&) {
                                    for (auto& x : t)
                                        if (x.name == "interface.latents") x = {x.name, {17, 16}, wrong};
                                })),
                   "'interface.latents' has shape (17, 16), expected (4, 16)");
    const std::vector<float> extra(16, 0.0f);
    expect_refused(load(rewrite("extra", [&](auto& t, auto&) { t.push_back({"goal_encoder.fc1.bias", {16}, extra}); })),
                   "unexpected tensor 'goal_encoder.fc1.bias'");
}

TEST_F(PolicyCheckpointTest, RefusesBadMetadata) {
    expect_refused(load(rewrite("fmt", [](auto&, auto& m) { m.erase("format"); })), "'format'");
    expect_refused(load(rewrite("nocfg", [](auto&, auto& m) { m.erase("config"); })), "no 'config'");
    expect_refused(load(rewrite("badjson", [](auto&, auto& m) { m["config"] = "{"; })), "'config' is not valid JSON");
    expect_refused(load(rewrite("heads",
                                [](auto&, auto& m) {
                                    auto c = json::parse(m["config"]);
                                    c["n_heads"] = 3;
                                    m["config"] = c.dump();
                                })),
                   "divisible by n_heads");
    expect_refused(load(rewrite("key",
                                [](auto&, auto& m) {
                                    auto c = json::parse(m["config"]);
                                    c["dmodel"] = 3;
                                    m["config"] = c.dump();
                                })),
                   "unknown key 'dmodel'");
    expect_refused(load(rewrite("std",
                                [](auto&, auto& m) {
                                    auto n = json::parse(m["normalization"]);
                                    n["action_std"][2] = 0.0;
                                    m["normalization"] = n.dump();
                                })),
                   "action_std must be > 0");
    expect_refused(load(rewrite("statedim",
                                [](auto&, auto& m) {
                                    auto n = json::parse(m["normalization"]);
                                    n["state_mean"] = {1.0, 2.0};
                                    m["normalization"] = n.dump();
                                })),
                   "state_mean has 2 values, expected 8");
    expect_refused(load(rewrite("vocab", [](auto&, auto& m) { m["vocabulary"] = R"(["pick","cube"])"; })),
                   "entry 0 must be");
    expect_refused(load(rewrite("dup", [](auto&, auto& m) { m["vocabulary"] = R"(["<unk>","cube","cube"])"; })),
                   "appears twice");
}

TEST_F(PolicyCheckpointTest, ConvStemTensorsAreNamedAndShapedLikeTorchConvolutions) {
    // 32x32 images, patch 8: three stride-2 layers of 6, 12, 24 channels, then patch_embed (d, 24)
    lit::ModelConfig c = config_;
    c.image_size = 32, c.patch_size = 8, c.visual_stem = lit::VisualStem::conv, c.stem_width = 6;
    lit::write_random_checkpoint(path("conv.safetensors"), c, {"<unk>", "cube"}, 2);
    const auto policy = lit::Policy::load(path("conv.safetensors"));
    EXPECT_EQ(policy->config().visual_stem, lit::VisualStem::conv);  // kept in the checkpoint's config
    const auto& t = policy->checkpoint().tensors();
    const std::vector<std::pair<std::string, std::vector<int64_t>>> want = {
        {"backbone.stem.0.weight", {6, 3, 3, 3}},   {"backbone.stem.0.bias", {6}},
        {"backbone.stem.1.weight", {12, 6, 3, 3}},  {"backbone.stem.1.bias", {12}},
        {"backbone.stem.2.weight", {24, 12, 3, 3}}, {"backbone.stem.2.bias", {24}},
        {"backbone.patch_embed.weight", {16, 24}},  {"backbone.pos_embed", {16, 16}}};
    for (const auto& [name, shape] : want) {
        ASSERT_TRUE(t.count(name)) << name;
        EXPECT_EQ(t.at(name).shape, shape) << name;
    }
    EXPECT_FALSE(t.count("backbone.stem.3.weight"));
    // the patch stem has none of them, and a conv stem needs a power-of-two patch
    EXPECT_FALSE(lit::Policy::load(path("good.safetensors"))->checkpoint().tensors().count("backbone.stem.0.weight"));
    c.image_size = 36, c.patch_size = 12;
    expect_refused([&] { c.validate(); }, "power-of-two patch_size");
}

TEST_F(PolicyCheckpointTest, EveryVariantHasTheTensorsOfItsPartsNamedByHand) {
    // written from docs/model.md, not from expected_tensors(): the parts each conditioning owns, and the
    // expert block's tensors per coupling (cross: adaLN of 9 d for self-attention, cross-attention and MLP)
    using Parts = std::set<std::string>;
    const std::vector<std::pair<lit::Conditioning, Parts>> parts = {
        {lit::Conditioning::baseline, {"backbone", "expert", "pose_decoder"}},
        {lit::Conditioning::stage1, {"backbone", "expert", "goal_encoder", "pose_decoder"}},
        {lit::Conditioning::language_state, {"backbone", "expert", "pose_decoder"}},
        {lit::Conditioning::lit, {"backbone", "expert", "interface", "pose_decoder"}},
        {lit::Conditioning::lit_direct_visual, {"backbone", "expert", "interface", "pose_decoder"}}};
    const int64_t d = config_.d_model;
    for (const auto& [cond, want] : parts)
        for (auto coupling : {lit::Coupling::cross, lit::Coupling::joint}) {
            lit::ModelConfig c = config_;
            c.conditioning = cond, c.coupling = coupling;
            c.pose_decoder = c.uses_interface() ? lit::PoseDecoder::latent : lit::PoseDecoder::backbone;
            const std::string p = path("v.safetensors");
            lit::write_random_checkpoint(p, c, {"<unk>", "cube"}, 1);
            auto policy = lit::Policy::load(p);
            SCOPED_TRACE(lit::to_string(cond) + "/" + lit::to_string(coupling));
            EXPECT_EQ(policy->config().conditioning, cond);
            const auto& t = policy->checkpoint().tensors();
            Parts got;
            for (const auto& [name, _] : t) got.insert(name.substr(0, name.find('.')));
            EXPECT_EQ(got, want);
            auto shape = [&](const std::string& name) {
                return t.count(name) ? t.at(name).shape : std::vector<int64_t>{};
            };
            const bool cross = coupling == lit::Coupling::cross;
            EXPECT_EQ(shape("expert.layers.1.ada.weight"), (std::vector<int64_t>{(cross ? 9 : 6) * d, d}));
            EXPECT_EQ(t.count("expert.layers.1.ca.kv.weight"), cross ? 1u : 0u);
            EXPECT_EQ(t.count("expert.layers.1.attn.cond_kv.weight"), cross ? 0u : 1u);
            EXPECT_EQ(shape("expert.action_pos"), (std::vector<int64_t>{config_.horizon, d}));
            EXPECT_EQ(shape("backbone.tok_embed"), (std::vector<int64_t>{2, d}));  // the vocabulary's size
            EXPECT_EQ(shape("pose_decoder.fc2.weight"), (std::vector<int64_t>{8, d}));  // g in R^8
            if (want.count("interface")) {
                EXPECT_EQ(shape("interface.latents"), (std::vector<int64_t>{config_.n_latents, d}));
                EXPECT_EQ(shape("interface.blocks.0.ca_vis.kv.weight"), (std::vector<int64_t>{2 * d, d}));
                EXPECT_EQ(shape("interface.blocks.0.ca_sem.kv.weight"), (std::vector<int64_t>{2 * d, d}));
            }
            if (want.count("goal_encoder")) {  // the paper's 3-layer MLP from g (R^8) to goal tokens
                EXPECT_EQ(shape("goal_encoder.fc1.weight"), (std::vector<int64_t>{d, 8}));
                EXPECT_EQ(shape("goal_encoder.fc2.weight"), (std::vector<int64_t>{d, d}));
                EXPECT_EQ(shape("goal_encoder.fc3.weight"), (std::vector<int64_t>{config_.n_goal_tokens * d, d}));
            }
        }
}

}  // namespace
