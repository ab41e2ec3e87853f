// test_sim_eval: the shared episode loop replans every n_exec actions, a checkpoint drives it in-process, and
// the report's Overall is the unweighted mean of the perturbation dimensions.
#include "eval.h"
#include "tasks.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <filesystem>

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
    evaluate({{ep}, {ep}}, [](const Env&) { return std::make_unique<CountingPlanner>(); }, 4, 1, 16, false, 1, prefix);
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
    EXPECT_NE(to_markdown(s).find("| camera | 75.0% (3/4)"), std::string::npos);
}

}  // namespace
