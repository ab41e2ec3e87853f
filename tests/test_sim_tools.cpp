// test_sim_tools: lit-sim's subcommands run as a user runs them (a child process on tiny inputs), what they print
// and write compared with the simulator library called directly, and their errors checked.
#include "collect.h"
#include "dataset.h"
#include "lit/policy.h"
#include "env.h"
#include "perturb.h"
#include "pretrain_data.h"
#include "tasks.h"
#include "tool_run.h"

#include <H5Cpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

namespace {

using namespace lit::sim;
namespace fs = std::filesystem;

const std::string sim = LIT_SIM_BIN;

class SimTools : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("lit_sim_tools_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    std::string path(const std::string& name) const { return (dir_ / name).string(); }
    fs::path dir_;
};

std::vector<std::string> lines(const std::string& text) {
    std::vector<std::string> out;
    std::istringstream in(text);
    for (std::string l; std::getline(in, l);) out.push_back(l);
    return out;
}

// (actions, agentview frames) of one demonstration, as stored
std::pair<std::vector<float>, std::vector<uint8_t>> read_demo(const std::string& file, int demo) {
    H5::H5File f(file, H5F_ACC_RDONLY);
    H5::Group g = f.openGroup("data/demo_" + std::to_string(demo));
    auto read = [](H5::DataSet ds, auto& out, const H5::PredType& type) {
        H5::DataSpace s = ds.getSpace();
        out.resize(s.getSimpleExtentNpoints());
        ds.read(out.data(), type);
    };
    std::vector<float> actions;
    std::vector<uint8_t> frames;
    read(g.openDataSet("actions"), actions, H5::PredType::NATIVE_FLOAT);
    read(g.openDataSet("obs/agentview_rgb"), frames, H5::PredType::NATIVE_UINT8);
    return {actions, frames};
}

TEST_F(SimTools, TasksListsEachSuiteAndNamesAnUnknownOne) {
    for (const std::string suite : {"goal", "long", "all"}) {
        const ToolRun r = run_tool(sim + " tasks --suite " + suite);
        ASSERT_EQ(r.status, 0) << r.out;
        std::vector<std::string> expected;
        for (const Task* t : suite_tasks(suite)) expected.push_back(t->name);
        EXPECT_EQ(lines(r.out), expected) << suite;
    }
    EXPECT_EQ(lines(run_tool(sim + " tasks --suite all").out).size(), 16u);  // 4 suites x 4 tasks (docs/sim.md)
    const ToolRun bad = run_tool(sim + " tasks --suite gaol");
    EXPECT_EQ(bad.status, 1) << bad.out;
    EXPECT_NE(bad.out.find("unknown suite gaol"), std::string::npos) << bad.out;
}

TEST_F(SimTools, CollectWritesWhatTheLibraryCollects) {
    const std::string task = "goal_red_cube_plate";
    const ToolRun r = run_tool(sim + " collect --task " + task + " --demos 1 --size 16 --seed 3 --jobs 1 --out " + path("cli"));
    ASSERT_EQ(r.status, 0) << r.out;
    // the library with the same seed and the CLI's default slip probability (0.25) makes the same demonstration
    const std::string ref = path("ref.hdf5");
    int attempts = 0;
    {
        Env env(16);
        DatasetWriter w(ref, find_task(task), {{"env_name", "lit-sim"}});
        attempts = collect_demos(env, find_task(task), 1, 3, w, 0.25);
    }
    EXPECT_NE(r.out.find("1 demos kept of " + std::to_string(attempts) + " attempts"), std::string::npos) << r.out;
    const std::string file = path("cli/" + task + "_demo.hdf5");
    ASSERT_TRUE(fs::exists(file)) << r.out;
    const auto [actions, frames] = read_demo(file, 0);
    const auto [ref_actions, ref_frames] = read_demo(ref, 0);
    EXPECT_EQ(actions, ref_actions);
    EXPECT_EQ(frames.size(), actions.size() / 7 * 16 * 16 * 3);
    EXPECT_EQ(frames, ref_frames);
    // the seed is recorded with the file, as LIBERO records its env_args
    H5::H5File f(file, H5F_ACC_RDONLY);
    H5::Attribute a = f.openGroup("data").openAttribute("env_args");
    std::string env_args;
    a.read(a.getStrType(), env_args);
    EXPECT_EQ(nlohmann::json::parse(env_args)["env_kwargs"]["seed"], 3);

    const ToolRun small = run_tool(sim + " collect --task " + task + " --size 4 --out " + path("small"));
    EXPECT_NE(small.status, 0);
    EXPECT_NE(small.out.find("--size"), std::string::npos) << small.out;
    const ToolRun unknown = run_tool(sim + " collect --task goal_blue_cube_moon --out " + path("unknown"));
    EXPECT_EQ(unknown.status, 1);
    EXPECT_NE(unknown.out.find("unknown task goal_blue_cube_moon"), std::string::npos) << unknown.out;
}

TEST_F(SimTools, RenderWritesTheFirstFramesAndPrintsTheInstruction) {
    const std::string task = "spatial_left_cube_plate";
    const Episode ep = make_episode(find_task(task), 5);
    const ToolRun r = run_tool(sim + " render --task " + task + " --seed 5 --size 32 --out " + path("frames"));
    ASSERT_EQ(r.status, 0) << r.out;
    EXPECT_EQ(lines(r.out), std::vector<std::string>{ep.instruction});
    Env env(32);
    env.load(ep.scene);
    const Obs o = env.observe();
    for (auto [name, expected] : {std::pair{"agentview", &o.agentview}, std::pair{"wrist", &o.wrist}}) {
        cv::Mat bgr = cv::imread(path(std::string("frames/") + name + ".png"), cv::IMREAD_COLOR), rgb;
        ASSERT_FALSE(bgr.empty()) << name;
        EXPECT_EQ(bgr.rows, 32);
        EXPECT_EQ(bgr.cols, 32);
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        EXPECT_EQ(std::vector<uint8_t>(rgb.data, rgb.data + rgb.total() * 3), *expected) << name;
    }
    // the state beside the frames, as lit-infer --state reads it
    std::ifstream state_file(path("frames/state.csv"));
    std::string csv;
    std::getline(state_file, csv);
    std::vector<float> state;
    std::stringstream ss(csv);
    for (std::string item; std::getline(ss, item, ',');) state.push_back(std::stof(item));
    const auto want = o.state();
    ASSERT_EQ(state.size(), want.size()) << csv;
    for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(state[i], want[i], 1e-5f) << i;
    const ToolRun missing = run_tool(sim + " render --task " + task + " --manifest " + path("none.json") + " --instance x --out " +
                                     path("f2"));
    EXPECT_EQ(missing.status, 1) << missing.out;
}

// lit-sim intervene on a tiny random policy: one row per intervention, the same runs in PREFIX.json with their
// paths (the distance column recomputed from them here), the plot written; an unknown task is refused.
TEST_F(SimTools, IntervenePrintsEachRunAndWritesItsPaths) {
    lit::ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 4, c.mlp_ratio = 2, c.image_size = 16, c.patch_size = 8;
    c.max_lang_tokens = 8, c.horizon = 4, c.n_latents = 4, c.flow_steps = 2;
    const std::string ckpt = path("tiny.safetensors");
    lit::write_random_checkpoint(ckpt, c, {"<unk>", "put", "the", "red", "cube", "on", "plate"}, 1);
    const ToolRun r = run_tool("OMP_NUM_THREADS=1 " + sim + " intervene --checkpoint " + ckpt +
                               " --task goal_red_cube_plate --seed 5 --size 16 --out " + path("iv/fig"));
    ASSERT_EQ(r.status, 0) << r.out;
    std::ifstream in(path("iv/fig.json"));
    const nlohmann::json j = nlohmann::json::parse(in);
    ASSERT_EQ(j["runs"].size(), 4u);
    auto grip = [&](size_t k) { return j["runs"][k]["grip"].get<std::vector<std::array<float, 3>>>(); };
    for (size_t k = 0; k < 4; ++k) {
        const auto& run = j["runs"][k];
        const std::string name = run["intervention"];
        EXPECT_NE(r.out.find("\n" + name + " "), std::string::npos) << r.out;
        EXPECT_EQ(int(grip(k).size()), run["steps"].get<int>()) << name;
        // mean distance to the clean path, the shorter one held at its end
        const auto a = grip(k), b = grip(0);
        double sum = 0;
        for (size_t s = 0; s < std::max(a.size(), b.size()); ++s) {
            const auto& p = a[std::min(s, a.size() - 1)];
            const auto& q = b[std::min(s, b.size() - 1)];
            sum += std::hypot(double(p[0] - q[0]), double(p[1] - q[1]), double(p[2] - q[2]));
        }
        EXPECT_NEAR(run["distance_to_clean_m"].get<double>(), sum / double(std::max(a.size(), b.size())), 1e-6) << name;
    }
    EXPECT_EQ(j["runs"][3]["instruction"], find_task("goal_red_cube_bowl").instruction);
    EXPECT_FALSE(cv::imread(path("iv/fig.png")).empty());
    const ToolRun unknown = run_tool(sim + " intervene --checkpoint " + ckpt + " --task nope --out " + path("iv/x"));
    EXPECT_EQ(unknown.status, 1) << unknown.out;
    EXPECT_NE(unknown.out.find("unknown task nope"), std::string::npos) << unknown.out;
}

TEST_F(SimTools, ManifestWritesTheLibrarysInstancesAndRenderFindsOne) {
    const std::string file = path("m/manifest.json");
    const ToolRun r = run_tool(sim + " manifest --suite goal --per-level 1 --seed 9 --out " + file);
    ASSERT_EQ(r.status, 0) << r.out;
    const std::vector<Instance> expected = make_manifest(suite_tasks("goal"), 1, 9);
    EXPECT_EQ(expected.size(), 7u * 5u * 4u);  // 7 dimensions x 5 levels x 4 tasks
    EXPECT_EQ(lines(r.out), std::vector<std::string>{std::to_string(expected.size()) + " instances written to " + file});
    std::ifstream in(file);
    const std::vector<Instance> got = manifest_from_json(nlohmann::json::parse(in));
    ASSERT_EQ(got.size(), expected.size());
    for (size_t i = 0; i < got.size(); ++i) {
        EXPECT_EQ(got[i].id, expected[i].id);
        EXPECT_EQ(got[i].task, expected[i].task);
        EXPECT_EQ(got[i].dimension, expected[i].dimension);
        EXPECT_EQ(got[i].level, expected[i].level);
        EXPECT_EQ(got[i].seed, expected[i].seed);
        EXPECT_EQ(got[i].params, expected[i].params) << got[i].id;
    }
    // an instance renders with its perturbation: its instruction is the instance's, not the task's own
    const Instance& lang = *std::find_if(got.begin(), got.end(), [](const Instance& i) { return i.dimension == "language" && i.level == 5; });
    const ToolRun frames = run_tool(sim + " render --manifest " + file + " --instance " + lang.id + " --size 16 --out " + path("f"));
    ASSERT_EQ(frames.status, 0) << frames.out;
    EXPECT_EQ(lines(frames.out), std::vector<std::string>{instantiate(lang).instruction});
    EXPECT_NE(instantiate(lang).instruction, find_task(lang.task).instruction);
    const ToolRun none = run_tool(sim + " render --manifest " + file + " --instance nope --out " + path("g"));
    EXPECT_EQ(none.status, 1);
    EXPECT_NE(none.out.find("no instance nope in " + file), std::string::npos) << none.out;
}

// a spent report seed evaluated again: said on stderr, on the record's first line and in the report; an unspent
// one is not; a bad registry stops the evaluation before any episode with an error naming the file
TEST_F(SimTools, EvaluatingASpentReportSeedAgainWarnsEverywhereItWrites) {
    const std::string registry = path("seeds.json");
    std::ofstream(registry) << R"({"format": "lit-sim seed registry v1", "sets": [
        {"name": "decision", "kind": "decision", "seeds": [0]},
        {"name": "restated", "kind": "report", "seeds": [201], "spent": {"date": "2026-12-24", "reported": "85%"}},
        {"name": "next", "kind": "report", "seeds": [203]}]})";
    const auto eval = [&](int seed, const std::string& out, const std::string& reg) {
        return run_tool(sim + " eval-local --expert --size 0 --suite spatial --episodes 1 --jobs 1 --seed " +
                        std::to_string(seed) + " --seed-registry " + reg + " --out " + path(out));
    };
    const auto first_line = [&](const std::string& out) {
        std::ifstream in(path(out) + ".jsonl");
        std::string l;
        std::getline(in, l);
        return nlohmann::json::parse(l);
    };
    const ToolRun spent = eval(201, "spent", registry);
    ASSERT_EQ(spent.status, 0) << spent.out;
    const auto stderr_warnings = [](const ToolRun& r) {  // lines as stderr says them (the report's are bold)
        const auto all = lines(r.out);
        std::vector<std::string> w;
        std::copy_if(all.begin(), all.end(), std::back_inserter(w), [](const std::string& l) { return l.rfind("WARNING:", 0) == 0; });
        return w;
    };
    ASSERT_EQ(stderr_warnings(spent).size(), 1u) << spent.out;
    EXPECT_EQ(stderr_warnings(spent)[0].rfind("WARNING: seed 201 belongs to report set \"restated\", spent 2026-12-24", 0), 0u);
    const auto head = first_line("spent");
    ASSERT_EQ(head["warnings"].size(), 1u) << head;
    EXPECT_NE(head["warnings"][0].get<std::string>().find("spent 2026-12-24"), std::string::npos);
    const auto report = nlohmann::json::parse(std::ifstream(path("spent") + ".json"));
    EXPECT_EQ(report["warnings"], head["warnings"]);
    EXPECT_EQ(report["episodes"], 4);  // the episodes still run: a warning, not a refusal
    std::stringstream md;
    md << std::ifstream(path("spent") + ".md").rdbuf();
    EXPECT_EQ(md.str().rfind("**WARNING: seed 201", 0), 0u) << md.str();
    // a resume keeps the warning on the first line, even under a registry that no longer says so
    const std::string unspent = path("unspent.json");
    std::ofstream(unspent) << R"({"format": "lit-sim seed registry v1", "sets": [
        {"name": "restated", "kind": "report", "seeds": [201]}]})";
    const ToolRun resumed = eval(201, "spent", unspent);
    ASSERT_EQ(resumed.status, 0) << resumed.out;
    EXPECT_TRUE(stderr_warnings(resumed).empty()) << resumed.out;  // stderr says nothing now; the report keeps it
    EXPECT_EQ(first_line("spent")["warnings"], head["warnings"]);
    EXPECT_EQ(nlohmann::json::parse(std::ifstream(path("spent") + ".json"))["warnings"], head["warnings"]);

    for (const int seed : {0, 203}) {
        const ToolRun fresh = eval(seed, "fresh" + std::to_string(seed), registry);
        ASSERT_EQ(fresh.status, 0) << fresh.out;
        EXPECT_EQ(fresh.out.find("WARNING"), std::string::npos) << fresh.out;
        EXPECT_FALSE(first_line("fresh" + std::to_string(seed)).contains("warnings"));
    }
    EXPECT_NE(eval(203, "again203", registry).out.find("note: seed 203 belongs to report set \"next\""), std::string::npos);

    std::ofstream(path("bad.json")) << R"({"format": "lit-sim seed registry v1", "sets": [
        {"name": "a", "kind": "decision", "seeds": [0]}, {"name": "b", "kind": "report", "seeds": [0]}]})";
    const ToolRun bad = eval(0, "bad", path("bad.json"));
    EXPECT_EQ(bad.status, 1);
    EXPECT_NE(bad.out.find("lit-sim: seed registry " + path("bad.json") + ": seed 0 is in more than one set"),
              std::string::npos) << bad.out;
    EXPECT_FALSE(fs::exists(path("bad") + ".jsonl"));  // refused before anything ran
    const ToolRun missing = eval(0, "missing", path("nope.json"));
    EXPECT_EQ(missing.status, 1);
    EXPECT_NE(missing.out.find("seed registry " + path("nope.json") + ": cannot read it"), std::string::npos) << missing.out;
}

TEST_F(SimTools, PretrainDataWritesWhatTheLibraryWrites) {
    const ToolRun r = run_tool(sim + " pretrain-data --scenes 3 --seed 5 --size 16 --source tasks:camera --out " + path("cli.hdf5"));
    ASSERT_EQ(r.status, 0) << r.out;
    EXPECT_NE(r.out.find("3 scenes"), std::string::npos) << r.out;
    Env env(16);
    write_pretrain_data(env, path("lib.hdf5"), 3, 5, "tasks:camera");
    auto bytes = [](const std::string& file, const std::string& name) {
        H5::H5File f(file, H5F_ACC_RDONLY);
        H5::DataSet ds = f.openDataSet(name);
        std::vector<uint8_t> out(ds.getSpace().getSimpleExtentNpoints());
        ds.read(out.data(), H5::PredType::NATIVE_UINT8);
        return out;
    };
    EXPECT_EQ(bytes(path("cli.hdf5"), "agentview"), bytes(path("lib.hdf5"), "agentview"));
    EXPECT_EQ(bytes(path("cli.hdf5"), "questions"), bytes(path("lib.hdf5"), "questions"));
    const ToolRun bad = run_tool(sim + " pretrain-data --scenes 2 --source tasks:language --out " + path("x.hdf5"));
    EXPECT_EQ(bad.status, 1) << bad.out;
    EXPECT_NE(bad.out.find("language"), std::string::npos) << bad.out;
}

}  // namespace
