// test_tools: the engine's command-line tools run as a user runs them (child processes on tiny checkpoints),
// their printed results compared with the engine library called directly, and their errors checked.
#include "lit/checkpoint.h"
#include "lit/policy.h"
#include "tool_run.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

namespace {

namespace fs = std::filesystem;

std::vector<uint8_t> bytes_of(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class EngineTools : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("lit_tools_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    std::string path(const std::string& name) const { return (dir_ / name).string(); }
    fs::path dir_;
};

TEST_F(EngineTools, LitCkptInitWritesWhatInfoReports) {
    const std::string ck = path("t.safetensors");
    const ToolRun init = run_tool(std::string(LIT_CKPT_BIN) + " init --config configs/models/tiny.yaml --set d_model=48 --set n_latents=5 --out " + ck);
    ASSERT_EQ(init.status, 0) << init.out;
    const auto policy = lit::Policy::load(ck);
    EXPECT_EQ(policy->config().d_model, 48);
    EXPECT_EQ(policy->config().n_latents, 5);
    const ToolRun info = run_tool(std::string(LIT_CKPT_BIN) + " info " + ck);
    ASSERT_EQ(info.status, 0) << info.out;
    const auto j = nlohmann::json::parse(info.out.substr(info.out.find('{')));
    EXPECT_EQ(j["config"]["d_model"], 48);
    EXPECT_EQ(j["config"]["n_latents"], 5);
    EXPECT_EQ(j["file_bytes"].get<uintmax_t>(), fs::file_size(ck));
    EXPECT_EQ(j["metadata"]["format"], "lit-serve/1");
    // a file that is not a checkpoint is refused, saying what it looks like
    const ToolRun png = run_tool(std::string(LIT_CKPT_BIN) + " info examples/obs/agentview.png");
    EXPECT_NE(png.status, 0);
    EXPECT_NE(png.out.find("not a safetensors file (looks like PNG)"), std::string::npos) << png.out;
    const ToolRun bad = run_tool(std::string(LIT_CKPT_BIN) + " init --config configs/models/tiny.yaml --set d_modle=48 --out " + path("u.safetensors"));
    EXPECT_NE(bad.status, 0);
    EXPECT_NE(bad.out.find("d_modle"), std::string::npos) << bad.out;
    EXPECT_FALSE(fs::exists(path("u.safetensors")));
}

TEST_F(EngineTools, LitCkptAverageWritesTheMeanOfEveryTensor) {
    const std::string ckpt = LIT_CKPT_BIN, a = path("a.safetensors"), b = path("b.safetensors"), c = path("c.safetensors");
    for (auto [file, seed] : {std::pair{a, 1}, std::pair{b, 2}, std::pair{c, 3}})
        ASSERT_EQ(run_tool(ckpt + " init --config configs/models/tiny.yaml --seed " + std::to_string(seed) + " --out " + file).status, 0);
    const ToolRun r = run_tool(ckpt + " average " + a + " " + b + " " + c + " --out " + path("mean.safetensors"));
    ASSERT_EQ(r.status, 0) << r.out;
    const auto mean = lit::Policy::load(path("mean.safetensors"));
    const auto pa = lit::Policy::load(a), pb = lit::Policy::load(b), pc = lit::Policy::load(c);
    ASSERT_EQ(mean->checkpoint().tensors().size(), pa->checkpoint().tensors().size());
    size_t differing = 0;  // tensors where the three inputs differ (random init draws them per seed)
    for (const auto& [name, t] : pa->checkpoint().tensors()) {
        const lit::TensorView &m = mean->checkpoint().tensor(name), &tb = pb->checkpoint().tensor(name),
                              &tc = pc->checkpoint().tensor(name);
        ASSERT_EQ(m.shape, t.shape) << name;
        for (size_t k = 0; k < t.numel; ++k) {
            const double expected = (double(t.data[k]) + tb.data[k] + tc.data[k]) / 3;
            ASSERT_NEAR(m.data[k], expected, 1e-6 * (1 + std::abs(expected))) << name << "[" << k << "]";
        }
        differing += t.numel > 0 && t.data[0] != tb.data[0];
    }
    EXPECT_GT(differing, 0u);
    const auto from = nlohmann::json::parse(mean->checkpoint().metadata().at("averaged_from"));
    EXPECT_EQ(from, nlohmann::json({lit::content_hash(a), lit::content_hash(b), lit::content_hash(c)}));
    EXPECT_EQ(mean->checkpoint().metadata().at("config"), pa->checkpoint().metadata().at("config"));

    // another architecture is refused and nothing is written; so is a single checkpoint
    ASSERT_EQ(run_tool(ckpt + " init --config configs/models/tiny.yaml --set d_model=48 --out " + path("wide.safetensors")).status, 0);
    const ToolRun mixed = run_tool(ckpt + " average " + a + " " + path("wide.safetensors") + " --out " + path("x.safetensors"));
    EXPECT_EQ(mixed.status, 1);
    EXPECT_NE(mixed.out.find("has another config than"), std::string::npos) << mixed.out;
    EXPECT_FALSE(fs::exists(path("x.safetensors")));
    const ToolRun one = run_tool(ckpt + " average " + a + " --out " + path("y.safetensors"));
    EXPECT_EQ(one.status, 1);
    EXPECT_NE(one.out.find("at least two"), std::string::npos) << one.out;
}

TEST_F(EngineTools, LitInferPrintsTheEnginesChunk) {
    const std::string ck = path("t.safetensors");
    ASSERT_EQ(run_tool(std::string(LIT_CKPT_BIN) + " init --config configs/models/tiny.yaml --out " + ck).status, 0);
    const std::string state = "0.1,-0.2,0.3,0,0.5,-0.1,0.04,-0.04";
    const ToolRun r = run_tool("OMP_NUM_THREADS=1 " + std::string(LIT_INFER_BIN) + " --checkpoint " + ck +
                      " --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png"
                      " --instruction 'pick up the red cube' --state " + state + " --seed 11");
    ASSERT_EQ(r.status, 0) << r.out;
    // the reference: the library on the same bytes, built here without the tool's helpers
    const auto agent = bytes_of("examples/obs/agentview.png"), wrist = bytes_of("examples/obs/wrist.png");
    lit::Observation o;
    o.images = {{"agentview", lit::ImageEncoding::png, 0, 0, agent}, {"wrist", lit::ImageEncoding::png, 0, 0, wrist}};
    o.instruction = "pick up the red cube";
    o.state = {0.1f, -0.2f, 0.3f, 0.0f, 0.5f, -0.1f, 0.04f, -0.04f};
    o.seed = 11;
    const auto want = lit::Policy::load(ck)->infer(o);
    ASSERT_TRUE(want.ok()) << want.error;
    std::istringstream lines(r.out);
    int rows = 0;
    for (std::string line; std::getline(lines, line);) {
        int h = -1;
        if (std::sscanf(line.c_str(), "  a[%d] =", &h) != 1) continue;
        std::istringstream nums(line.substr(line.find('=') + 1));
        for (int a = 0; a < want.action_dim; ++a) {
            float x = 0;
            ASSERT_TRUE(nums >> x) << line;
            EXPECT_NEAR(x, want.actions[size_t(h * want.action_dim + a)], 6e-5) << line;  // printed with 4 decimals
        }
        ++rows;
    }
    EXPECT_EQ(rows, want.horizon) << r.out;
    // a bad number names the flag and the token; the exit status says it failed
    const ToolRun bad = run_tool(std::string(LIT_INFER_BIN) + " --checkpoint " + ck +
                        " --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png"
                        " --instruction x --state 0,0,zero,0,0,0,0,0");
    EXPECT_NE(bad.status, 0);
    EXPECT_NE(bad.out.find("--state: 'zero' is not a number"), std::string::npos) << bad.out;
    // the tool says which engine threads it chose; a word the checkpoint does not know is named
    const ToolRun odd = run_tool(std::string(LIT_INFER_BIN) + " --checkpoint " + ck + " --threads 1" +
                        " --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png"
                        " --instruction 'grab the red cube' --state " + state);
    ASSERT_EQ(odd.status, 0) << odd.out;
    EXPECT_NE(odd.out.find("engine threads: 1, fixed by the command line"), std::string::npos) << odd.out;
    EXPECT_NE(odd.out.find("not in the vocabulary, read as <unk>: 'grab'"), std::string::npos) << odd.out;
    EXPECT_NE(run_tool(std::string(LIT_INFER_BIN) + " --threads none --checkpoint " + ck +
                  " --image agentview=examples/obs/agentview.png --instruction x --state " + state)
                  .out.find("--threads must be auto or a thread count"),
              std::string::npos);
}

// a mistyped flag gets CLI11's error and the closest real flags
TEST_F(EngineTools, MistypedFlagsGetASuggestion) {
    const ToolRun r = run_tool(std::string(LIT_INFER_BIN) + " --checkpoint x --images a=b --instruction x --state 0");
    EXPECT_NE(r.status, 0);
    EXPECT_NE(r.out.find("unknown flag --images; did you mean --image?"), std::string::npos) << r.out;
    const ToolRun sub = run_tool(std::string(LIT_CKPT_BIN) + " init --confg configs/models/tiny.yaml --out x");
    EXPECT_NE(sub.status, 0);
    EXPECT_NE(sub.out.find("unknown flag --confg; did you mean --config?"), std::string::npos) << sub.out;
    const ToolRun far = run_tool(std::string(LIT_CKPT_BIN) + " info --zzzzzzzz x");
    EXPECT_NE(far.status, 0);
    EXPECT_NE(far.out.find("unknown flag --zzzzzzzz"), std::string::npos) << far.out;
    EXPECT_EQ(far.out.find("did you mean"), std::string::npos) << far.out;  // nothing close: no guess
    // a prefix of a real flag is suggested whole
    const ToolRun prefix = run_tool(std::string(LIT_INFER_BIN) + " --check x");
    EXPECT_NE(prefix.out.find("did you mean --checkpoint?"), std::string::npos) << prefix.out;
}

// every message starts with the tool's name (the unknown-flag one started ": "); a mistyped subcommand is named,
// with every subcommand and the closest one (CLI11 said only "A subcommand is required")
TEST_F(EngineTools, CliErrorsNameTheToolAndTheMistypedWord) {
    const ToolRun flag = run_tool(std::string(LIT_CKPT_BIN) + " info --zzzzzzzz x");
    EXPECT_EQ(flag.out.rfind("lit-ckpt: unknown flag --zzzzzzzz", 0), 0u) << flag.out;
    const ToolRun sub = run_tool(std::string(LIT_CKPT_BIN) + " inti --out x");
    EXPECT_NE(sub.status, 0);
    EXPECT_EQ(sub.out.rfind("lit-ckpt: unknown subcommand 'inti' (subcommands: init, info, average", 0), 0u) << sub.out;
    EXPECT_NE(sub.out.find("; did you mean init"), std::string::npos) << sub.out;  // (or info: as close)
    const ToolRun none = run_tool(std::string(LIT_CKPT_BIN) + " info");  // CLI11's own messages too
    EXPECT_NE(none.status, 0);
    EXPECT_EQ(none.out.rfind("lit-ckpt: ", 0), 0u) << none.out;
    EXPECT_EQ(run_tool(std::string(LIT_CKPT_BIN) + " --help").status, 0);  // help is no error
}

}  // namespace
