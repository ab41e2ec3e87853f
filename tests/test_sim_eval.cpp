// test_sim_eval: the shared episode loop replans every n_exec actions, a checkpoint drives it in-process, and
// the report's Overall is the unweighted mean of the perturbation dimensions.
#include "eval.h"
#include "tasks.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <csignal>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

namespace {

using namespace lit::sim;

// returns chunks of 8 small +x moves and counts the calls.
struct CountingPlanner : Planner {
    int calls = 0;
    void reset(const Episode&) override { calls = 0; }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override {
        EXPECT_FALSE(instruction.empty());
        EXPECT_EQ(obs.agentview.size(), size_t(obs.size * obs.size * 3));
        ++calls;
        return std::vector<Action>(8, Action{0.1f, 0, 0, 0, 0, 0, -1});
    }
};

TEST(SimEval, LoopReplansEveryNExecActions) {
    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 10;
    Episode ep = make_episode(t, 0);
    ep.task = &t;
    Env env(8);
    CountingPlanner p;
    int steps = 0;
    EpisodeResult r = run_episode(env, ep, p, 4, [&](const Obs&, const Action&) { ++steps; });
    EXPECT_FALSE(r.success);
    EXPECT_EQ(r.steps, 10);
    EXPECT_EQ(steps, 10);
    EXPECT_EQ(p.calls, 3);  // steps 0, 4, 8
    r = run_episode(env, ep, p, 8);
    EXPECT_EQ(p.calls, 2);
}

TEST(SimEval, CheckpointPlansInProcess) {
    lit::ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 4, c.mlp_ratio = 2, c.image_size = 16, c.patch_size = 8;
    c.max_lang_tokens = 8, c.horizon = 4, c.n_latents = 4, c.flow_steps = 2;
    auto path = (std::filesystem::temp_directory_path() / ("lit_sim_ckpt_" + std::to_string(::getpid()) + ".safetensors")).string();
    lit::write_random_checkpoint(path, c, {"<unk>", "put", "the", "red", "cube", "on", "plate"}, 1);
    auto policy = lit::Policy::load(path);
    std::filesystem::remove(path);

    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 6;
    Episode ep = make_episode(t, 0);
    ep.task = &t;
    std::vector<Outcome> out = evaluate({{ep}, {ep}}, [&](const Env&) { return std::make_unique<PolicyPlanner>(policy); },
                                        2, 2, 16, false);
    ASSERT_EQ(out.size(), 2u);
    for (const auto& o : out) {
        EXPECT_EQ(o.task, "goal_red_cube_plate");
        EXPECT_EQ(o.steps, 6);
        EXPECT_FALSE(o.success);
    }
}

// the first `videos` episodes are recorded, one frame per step, agentview beside wrist; the others are not.
TEST(SimEval, RecordsRolloutVideosOfTheFirstEpisodes) {
    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 7;
    Episode ep = make_episode(t, 0);
    ep.task = &t;
    const auto prefix = (std::filesystem::temp_directory_path() / ("lit_sim_video_" + std::to_string(::getpid()))).string();
    evaluate({{ep, "nominal", 0, 0}, {ep, "nominal", 0, 1}}, [](const Env&) { return std::make_unique<CountingPlanner>(); },
             4, 1, 16, false, 1, prefix);
    const std::string first = prefix + "_0_goal_red_cube_plate.avi", second = prefix + "_1_goal_red_cube_plate.avi";
    EXPECT_FALSE(std::filesystem::exists(second));
    cv::VideoCapture video(first);
    ASSERT_TRUE(video.isOpened());
    int frames = 0;
    for (cv::Mat frame; video.read(frame); ++frames) EXPECT_EQ(frame.size(), cv::Size(32, 16));
    EXPECT_EQ(frames, 7);
    std::filesystem::remove(first);
}

TEST(SimEval, SuccessChartDrawsOneBarPerSuiteAndDimension) {
    Outcome a{"goal", "goal_red_cube_plate", "nominal", 0, true, 5}, b{"goal", "goal_red_cube_plate", "nominal", 0, false, 9};
    const auto path = (std::filesystem::temp_directory_path() / ("lit_sim_chart_" + std::to_string(::getpid()) + ".png")).string();
    write_success_chart(summarize({a, b}), path);
    const cv::Mat img = cv::imread(path);
    std::filesystem::remove(path);
    ASSERT_FALSE(img.empty());
    // bar colour (BGR 180, 120, 40) fills half the plot height for 50%: count its rows in the first bar's column
    int rows = 0;
    for (int y = 0; y < img.rows; ++y) rows += img.at<cv::Vec3b>(y, 50) == cv::Vec3b(180, 120, 40);
    EXPECT_NEAR(rows, (360 - 110 - 40) / 2, 2);
}

TEST(SimEval, OverallIsTheUnweightedMeanOfDimensions) {
    std::vector<Outcome> o = {{"goal", "a", "camera", 1, true, 5},  {"goal", "a", "camera", 2, true, 5},
                              {"goal", "a", "camera", 3, false, 5}, {"goal", "b", "camera", 1, true, 5},
                              {"long", "c", "lighting", 1, false, 9}, {"goal", "a", "nominal", 0, true, 5}};
    auto s = summarize(o);
    EXPECT_DOUBLE_EQ(s["dimensions"]["camera"]["success_rate"].get<double>(), 0.75);
    EXPECT_DOUBLE_EQ(s["overall"].get<double>(), (0.75 + 0.0) / 2);  // nominal is not a dimension
    EXPECT_EQ(s["dimensions"]["camera"]["levels"]["1"]["successes"], 2);
    EXPECT_EQ(s["suites"]["goal"]["episodes"], 5);
    EXPECT_NE(to_markdown(s).find("| camera | 75.0% (3/4) [30, 95]"), std::string::npos);  // with its Wilson interval
}

TEST(SimEval, WilsonIntervalMatchesTheFormula) {
    // 17/40: p = 0.425, z = 1.96 -> [0.2851, 0.5780] (Wilson 1927; e.g. statsmodels proportion_confint method="wilson")
    const auto [lo, hi] = wilson95(17, 40);
    EXPECT_NEAR(lo, 0.2851, 2e-4);
    EXPECT_NEAR(hi, 0.5780, 2e-4);
    const auto [lo0, hi0] = wilson95(0, 10);  // no success still leaves room above 0
    EXPECT_DOUBLE_EQ(lo0, 0.0);
    EXPECT_NEAR(hi0, 0.2775, 5e-4);
    const auto [lo1, hi1] = wilson95(10, 10);
    EXPECT_NEAR(lo1, 0.7225, 5e-4);
    EXPECT_DOUBLE_EQ(hi1, 1.0);
}

// lit-sim eval-local as a child process; returns its pid.
pid_t spawn_eval(const std::string& out, int episodes) {
    const std::string eps = std::to_string(episodes);
    const pid_t pid = fork();
    if (pid == 0) {
        const int devnull = ::open("/dev/null", O_WRONLY);
        dup2(devnull, 1), dup2(devnull, 2);
        execl(LIT_SIM_BIN, "lit-sim", "eval-local", "--expert", "--size", "16", "--suite", "goal", "--episodes", eps.c_str(),
              "--jobs", "2", "--out", out.c_str(), (char*)nullptr);
        _exit(127);
    }
    return pid;
}

int wait_exit(pid_t pid) {
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

size_t lines_of(const std::string& path) {
    std::ifstream in(path);
    size_t n = 0;
    for (std::string l; std::getline(in, l);) ++n;
    return n;
}

// (id, seed, success, steps) of every recorded episode
std::set<std::tuple<int, uint64_t, bool, int>> records(const std::string& jsonl) {
    std::ifstream in(jsonl);
    std::string line;
    std::getline(in, line);  // settings
    std::set<std::tuple<int, uint64_t, bool, int>> out;
    while (std::getline(in, line)) {
        const Outcome o = outcome_from_json(nlohmann::json::parse(line));
        EXPECT_TRUE(out.insert({o.id, o.seed, o.success, o.steps}).second) << "episode " << o.id << " recorded twice";
    }
    return out;
}

TEST(SimEval, AnEvaluationKilledPartWayResumesToTheUninterruptedReport) {
    const auto dir = std::filesystem::temp_directory_path() / ("lit_sim_resume_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const std::string whole = (dir / "whole").string(), cut = (dir / "cut").string();
    ASSERT_EQ(wait_exit(spawn_eval(whole, 4)), 0);  // 16 episodes, uninterrupted

    // the same evaluation, SIGKILLed once a few episodes are recorded (mid-episode for the others)
    const pid_t pid = spawn_eval(cut, 4);
    while (lines_of(cut + ".jsonl") < 1 + 3) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    kill(pid, SIGKILL);
    ASSERT_EQ(wait_exit(pid), 128 + SIGKILL);
    const size_t kept = lines_of(cut + ".jsonl") - 1;
    ASSERT_LT(kept, 16u) << "the run finished before it could be killed";
    EXPECT_FALSE(std::filesystem::exists(cut + ".json"));  // no report yet: it is derived at the end

    ASSERT_EQ(wait_exit(spawn_eval(cut, 4)), 0);  // resumed: runs only what is missing
    EXPECT_EQ(records(cut + ".jsonl"), records(whole + ".jsonl"));
    const auto summary = [](const std::string& p) {
        auto j = nlohmann::json::parse(std::ifstream(p + ".json"));
        return std::pair{j["tasks"], j["suites"]};
    };
    EXPECT_EQ(summary(cut), summary(whole));

    // other settings on the same records are refused, and the records are left alone
    const size_t before = lines_of(cut + ".jsonl");
    EXPECT_EQ(wait_exit(spawn_eval(cut, 5)), 1);
    EXPECT_EQ(lines_of(cut + ".jsonl"), before);
    std::filesystem::remove_all(dir);
}

TEST(SimEval, RecordDropsATornLastLineAndRefusesAnotherPolicyVersion) {
    const auto path = (std::filesystem::temp_directory_path() / ("lit_sim_rec_" + std::to_string(::getpid()) + ".jsonl")).string();
    const nlohmann::json settings = {{"planner", "checkpoint abc"}, {"episodes", 3}};
    {
        EvalRecord r(path, settings);
        r.append({"goal", "a", "nominal", 0, true, 5, 0, 11, "abc"});
        r.append({"goal", "a", "nominal", 0, false, 9, 1, 12, "abc"});
    }
    std::ofstream(path, std::ios::app) << R"({"suite":"goal","task":"a","dim)";  // a crash mid-write
    EvalRecord again(path, settings);
    ASSERT_EQ(again.done().size(), 2u);
    EXPECT_EQ(again.done()[1].steps, 9);
    EXPECT_THROW(again.append({"goal", "a", "nominal", 0, true, 5, 2, 13, "def"}), std::runtime_error);
    again.append({"goal", "a", "nominal", 0, true, 7, 2, 13, "abc"});
    EXPECT_EQ(EvalRecord(path, settings).done().size(), 3u);
    EXPECT_THROW(EvalRecord(path, {{"planner", "checkpoint other"}, {"episodes", 3}}), std::runtime_error);
    std::filesystem::remove(path);
}

}  // namespace
