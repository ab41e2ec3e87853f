// test_sim_eval: the shared episode loop replans every n_exec actions, a checkpoint drives it in-process, and
// the report's Overall is the unweighted mean of the perturbation dimensions.
#include "eval.h"
#include "report.h"
#include "tasks.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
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

// closes the fingers on nothing: chunks of 8 "close", counting the calls and the fingers each one saw
struct ClosingPlanner : Planner {
    std::vector<int> planned_at;  // steps at which it was asked
    int step = 0;
    void reset(const Episode&) override { planned_at.clear(), step = 0; }
    std::vector<Action> plan(const Obs&, const std::string&) override {
        planned_at.push_back(step);
        return std::vector<Action>(8, Action{0, 0, 0, 0, 0, 0, 1});
    }
};

TEST(SimEval, WhileTheFingersHoldTheLoopReplansEveryHoldingActions) {
    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 24;
    Episode ep = make_episode(t, 0);
    ep.task = &t;
    Env env(8);
    ClosingPlanner p;
    std::vector<float> fingers;  // what each step sensed, before its action
    run_episode(env, ep, p, ExecRule(4, 1), [&](const Obs& o, const Action&) { fingers.push_back(o.gripper[0]), ++p.step; });
    ASSERT_EQ(fingers.size(), 24u);
    // the rule, replayed on what was sensed: a new chunk when 4 ran (open) or 1 ran (closed past held_fingers)
    std::vector<int> expected;
    for (int s = 0, since = 8; s < 24; ++s, ++since)
        if (since >= (fingers[size_t(s)] > held_fingers ? 1 : 4)) expected.push_back(s), since = 0;
    // the premise: the episode has steps of both kinds, so both settings were exercised
    ASSERT_LE(fingers.front(), held_fingers);
    ASSERT_GT(fingers.back(), held_fingers);
    EXPECT_EQ(p.planned_at, expected);
    EXPECT_GT(p.planned_at.size(), 24u / 4 + 2);  // more often than every 4 alone
    // without a holding setting it is every 4, closed or not
    p.step = 0;
    run_episode(env, ep, p, 4, [&](const Obs&, const Action&) { ++p.step; });
    EXPECT_EQ(p.planned_at, (std::vector<int>{0, 4, 8, 12, 16, 20}));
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
    // the executed actions are rows of the chunks Policy::infer gives for the observations planned from:
    // with n_exec 2, chunk k comes from step 2k's observation with seed (episode seed * 100003 + k)
    Env env(16);
    PolicyPlanner planner(policy, "v1");
    std::vector<Obs> seen;
    std::vector<Action> done;
    const EpisodeResult r = run_episode(env, ep, planner, 2, [&](const Obs& o, const Action& a) {
        seen.push_back(o);
        done.push_back(a);
    });
    EXPECT_FALSE(r.success);
    ASSERT_EQ(done.size(), 6u);
    std::vector<Action> first_rows;
    for (int step = 0; step < 6; ++step) {
        const int call = step / 2, row = step % 2;
        const lit::ActionChunk chunk = policy->infer(to_observation(seen[size_t(call) * 2], ep.instruction, ep.seed * 100003 + call));
        ASSERT_TRUE(chunk.ok()) << chunk.error;
        for (int i = 0; i < 7; ++i) EXPECT_FLOAT_EQ(done[size_t(step)][i], chunk.actions[size_t(row) * 7 + i]) << step << "/" << i;
        if (row == 0) first_rows.push_back(done[size_t(step)]);
    }
    EXPECT_NE(first_rows[0], first_rows[1]);  // new observations, new seeds: the chunks differ

    // through evaluate: every worker's planner reports the version it was given
    std::vector<Outcome> out = evaluate({{ep}, {ep}}, [&](const Env&) { return std::make_unique<PolicyPlanner>(policy, "v1"); },
                                        2, 2, 16, false);
    ASSERT_EQ(out.size(), 2u);
    for (const auto& o : out) {
        EXPECT_EQ(o.task, "goal_red_cube_plate");
        EXPECT_EQ(o.steps, 6);
        EXPECT_EQ(o.version, "v1");
    }
}

// ChunkDiff's figures by hand, and its refusal of chunks of another shape.
TEST(SimEval, ChunkDiffSumsAbsoluteDifferencesOverEveryValue) {
    auto chunk = [](std::vector<float> a) {  // one row of as many action dimensions as values
        lit::ActionChunk c;
        c.horizon = 1, c.action_dim = int(a.size());
        c.actions = std::move(a);
        return c;
    };
    ChunkDiff d;
    d.add(chunk({1, -2, 3}), chunk({1.5f, -2, 2}));  // |d| 0.5 0 1, |ref| 1.5 2 2
    d.add(chunk({0, 0, 0}), chunk({0, 0.25f, 0}));   // |d| 0 0.25 0
    const nlohmann::json s = d.summary();
    EXPECT_EQ(s["observations"], 2);
    EXPECT_EQ(s["values"], 6);
    EXPECT_DOUBLE_EQ(s["max_abs"].get<double>(), 1.0);
    EXPECT_DOUBLE_EQ(s["mean_abs"].get<double>(), 1.75 / 6);
    EXPECT_DOUBLE_EQ(s["mean_abs_reference"].get<double>(), 5.75 / 6);
    EXPECT_EQ(s["max_abs_per_dim"], nlohmann::json({0.5, 0.25, 1.0}));
    EXPECT_EQ(s["mean_abs_per_dim"], nlohmann::json({0.25, 0.125, 0.5}));
    EXPECT_THROW(d.add(chunk({1, 2}), chunk({1, 2, 3})), std::runtime_error);
    EXPECT_EQ(d.summary()["observations"], 2);
}

// with a reference, the driving policy's chunk still drives, and the reference is asked on the same observation
// with the same seed: the diff equals the one computed from both policies' own chunks.
TEST(SimEval, AReferencePolicyIsComparedOnEveryObservationWithoutDriving) {
    lit::ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 4, c.mlp_ratio = 2, c.image_size = 16, c.patch_size = 8;
    c.max_lang_tokens = 8, c.horizon = 4, c.n_latents = 4, c.flow_steps = 2;
    const auto dir = std::filesystem::temp_directory_path();
    const auto a_path = (dir / ("lit_sim_ref_a_" + std::to_string(::getpid()) + ".safetensors")).string();
    const auto b_path = (dir / ("lit_sim_ref_b_" + std::to_string(::getpid()) + ".safetensors")).string();
    const std::vector<std::string> vocab = {"<unk>", "put", "the", "red", "cube", "on", "plate"};
    lit::write_random_checkpoint(a_path, c, vocab, 1);
    lit::write_random_checkpoint(b_path, c, vocab, 2);  // another policy of the same shape: a nonzero difference
    auto policy = lit::Policy::load(a_path, {}, lit::CheckpointStorage::copied);
    auto reference = lit::Policy::load(b_path, {}, lit::CheckpointStorage::copied);
    std::filesystem::remove(a_path), std::filesystem::remove(b_path);

    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 6;
    Episode ep = make_episode(t, 0);
    ep.task = &t;
    Env env(16);
    PolicyPlanner planner(policy, "v1");
    auto diff = std::make_shared<ChunkDiff>();
    planner.compare_with(reference, diff);
    std::vector<Obs> seen;
    std::vector<Action> done;
    run_episode(env, ep, planner, 2, [&](const Obs& o, const Action& a) { seen.push_back(o), done.push_back(a); });
    ASSERT_EQ(done.size(), 6u);
    double max_abs = 0, sum_abs = 0;
    for (int call = 0; call < 3; ++call) {
        const lit::Observation o = to_observation(seen[size_t(call) * 2], ep.instruction, ep.seed * 100003 + call);
        const lit::ActionChunk mine = policy->infer(o), theirs = reference->infer(o);
        for (int i = 0; i < 7; ++i) EXPECT_FLOAT_EQ(done[size_t(call) * 2][i], mine.actions[size_t(i)]);
        for (size_t i = 0; i < mine.actions.size(); ++i) {
            const double d = std::abs(double(mine.actions[i]) - theirs.actions[i]);
            max_abs = std::max(max_abs, d), sum_abs += d;
        }
    }
    const nlohmann::json s = diff->summary();
    EXPECT_EQ(s["observations"], 3);
    EXPECT_EQ(s["values"], 3 * 4 * 7);
    EXPECT_GT(max_abs, 0);
    EXPECT_DOUBLE_EQ(s["max_abs"].get<double>(), max_abs);
    EXPECT_NEAR(s["mean_abs"].get<double>(), sum_abs / (3 * 4 * 7), 1e-12);
    const auto per_dim = s["max_abs_per_dim"].get<std::vector<double>>();
    ASSERT_EQ(per_dim.size(), 7u);
    EXPECT_DOUBLE_EQ(*std::max_element(per_dim.begin(), per_dim.end()), max_abs);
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
    // beside it the trace: state, action, then every object's position, one row per step; at the first step the
    // objects still rest where the layout put them
    const std::string trace_path = prefix + "_0_goal_red_cube_plate.csv";
    std::ifstream trace(trace_path);
    ASSERT_TRUE(trace.good());
    std::vector<std::vector<std::string>> rows;
    for (std::string line; std::getline(trace, line);) {
        std::vector<std::string> cells;
        std::stringstream cells_in(line);
        for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
        rows.push_back(cells);
    }
    std::filesystem::remove(trace_path);
    ASSERT_EQ(rows.size(), 8u);  // header + 7 steps
    const size_t first_object = 16;
    ASSERT_EQ(rows[0].size(), first_object + 3 * ep.scene.objects.size());
    for (const auto& row : rows) EXPECT_EQ(row.size(), rows[0].size());
    for (size_t k = 0; k < ep.scene.objects.size(); ++k) {
        const Object& obj = ep.scene.objects[k];
        const size_t c = first_object + 3 * k;
        SCOPED_TRACE(obj.name);
        EXPECT_EQ(rows[0][c], obj.name + "_x");
        EXPECT_EQ(rows[0][c + 2], obj.name + "_z");
        EXPECT_NEAR(std::stod(rows[1][c]), obj.x, 2e-3);
        EXPECT_NEAR(std::stod(rows[1][c + 1]), obj.y, 2e-3);
    }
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

TEST(SimEval, FailuresAreCountedPerSuiteByStageAndSurviveTheRecord) {
    auto failed = [](std::string suite, std::string stage, bool wrong) {
        Outcome o{suite, "t", "nominal", 0, false, 300};
        o.failure = stage, o.failed_goal = 0, o.wrong_object = wrong;
        return o;
    };
    Outcome ok{"goal", "t", "nominal", 0, true, 50};
    std::vector<Outcome> o = {ok, failed("goal", "grasp", true), failed("goal", "grasp", false),
                              failed("long", "place", false)};
    // a record written before failures were recorded reads back as "unrecorded"
    nlohmann::json old = to_json(failed("long", "", false));
    old.erase("failure"), old.erase("failed_goal"), old.erase("wrong_object");
    o.push_back(outcome_from_json(old));
    EXPECT_EQ(o.back().failure, "");
    EXPECT_EQ(o.back().failed_goal, -1);
    const Outcome round = outcome_from_json(to_json(o[1]));
    EXPECT_EQ(round.failure, "grasp");
    EXPECT_EQ(round.failed_goal, 0);
    EXPECT_TRUE(round.wrong_object);

    auto s = summarize(o);
    EXPECT_EQ(s["failures"]["goal"]["grasp"], 2);
    EXPECT_EQ(s["failures"]["goal"]["wrong_object"], 1);
    EXPECT_FALSE(s["failures"]["goal"].contains("reach"));
    EXPECT_EQ(s["failures"]["long"]["place"], 1);
    EXPECT_EQ(s["failures"]["long"]["unrecorded"], 1);
    const std::string md = to_markdown(s);
    EXPECT_NE(md.find("| goal | 2 | 0 | 2 | 0 | 0 | 0 | 0 | 1 |"), std::string::npos) << md;
    EXPECT_NE(md.find("| long | 2 | 0 | 0 | 0 | 1 | 0 | 1 | 0 |"), std::string::npos) << md;
}

// many short episodes on several workers: scene compilation, context creation and rendering of the workers
// interleave (the sanitizer suites run this too; the Mesa crash of docs/sim.md "Threads" came from such overlap)
TEST(SimEval, ManyShortEpisodesOnSeveralWorkersStayConsistent) {
    std::vector<Task> tasks;
    for (const char* name : {"goal_red_cube_plate", "long_red_bowl_blue_plate", "object_green_cube_bowl"}) {
        tasks.push_back(find_task(name));
        tasks.back().max_steps = 3;
    }
    std::vector<Job> jobs;
    for (int i = 0; i < 24; ++i) {
        Job j{make_episode(tasks[size_t(i) % 3], 100 + uint64_t(i))};
        j.ep.task = &tasks[size_t(i) % 3];
        j.id = i;
        jobs.push_back(j);
    }
    std::vector<int> seen;
    const auto out = evaluate(jobs, [](const Env&) { return std::make_unique<CountingPlanner>(); }, 2, 3, 16, false, 0, "",
                              [&](const Outcome& o) { seen.push_back(o.id); });
    ASSERT_EQ(out.size(), 24u);
    EXPECT_EQ(seen.size(), 24u);
    for (size_t i = 0; i < out.size(); ++i) {
        EXPECT_EQ(out[i].id, int(i));  // in job order, whatever order they finished in
        EXPECT_EQ(out[i].task, tasks[i % 3].name);
        EXPECT_EQ(out[i].seed, 100 + i);
        EXPECT_EQ(out[i].steps, 3);
    }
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

// lit-sim as a child process (the scripted expert on 16x16 cameras, goal suite); returns its pid.
pid_t spawn_sim(std::vector<std::string> args) {
    args.insert(args.begin(), "lit-sim");
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t pid = fork();
    if (pid == 0) {
        const int devnull = ::open("/dev/null", O_WRONLY);
        dup2(devnull, 1), dup2(devnull, 2);
        execv(LIT_SIM_BIN, argv.data());
        _exit(127);
    }
    return pid;
}

pid_t spawn_eval(const std::string& out, int episodes, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"eval-local", "--expert", "--size", "16", "--suite", "goal", "--episodes",
                                     std::to_string(episodes), "--jobs", "2", "--out", out};
    args.insert(args.end(), extra.begin(), extra.end());
    return spawn_sim(args);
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
    ASSERT_EQ(wait_exit(spawn_eval(whole, 2)), 0);  // 8 episodes, uninterrupted

    // the same evaluation, SIGKILLed once a few episodes are recorded (mid-episode for the others)
    const pid_t pid = spawn_eval(cut, 2);
    while (lines_of(cut + ".jsonl") < 1 + 2) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    kill(pid, SIGKILL);
    ASSERT_EQ(wait_exit(pid), 128 + SIGKILL);
    const size_t kept = lines_of(cut + ".jsonl") - 1;
    ASSERT_LT(kept, 8u) << "the run finished before it could be killed";
    EXPECT_FALSE(std::filesystem::exists(cut + ".json"));  // no report yet: it is derived at the end

    ASSERT_EQ(wait_exit(spawn_eval(cut, 2)), 0);  // resumed: runs only what is missing
    EXPECT_EQ(records(cut + ".jsonl"), records(whole + ".jsonl"));
    const auto summary = [](const std::string& p) {
        auto j = nlohmann::json::parse(std::ifstream(p + ".json"));
        return std::pair{j["tasks"], j["suites"]};
    };
    EXPECT_EQ(summary(cut), summary(whole));

    // other settings on the same records are refused, and the records are left alone
    const size_t before = lines_of(cut + ".jsonl");
    EXPECT_EQ(wait_exit(spawn_eval(cut, 3)), 1);
    EXPECT_EQ(lines_of(cut + ".jsonl"), before);
    std::filesystem::remove_all(dir);
}

TEST(SimEval, ShardedEvaluationMergesToTheUnshardedReport) {
    const auto dir = std::filesystem::temp_directory_path() / ("lit_sim_shard_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const auto p = [&](const std::string& n) { return (dir / n).string(); };
    ASSERT_EQ(wait_exit(spawn_eval(p("whole"), 2)), 0);
    ASSERT_EQ(wait_exit(spawn_eval(p("s0"), 2, {"--shard", "0/2"})), 0);
    ASSERT_EQ(wait_exit(spawn_eval(p("s1"), 2, {"--shard", "1/2"})), 0);
    EXPECT_EQ(records(p("s0") + ".jsonl").size() + records(p("s1") + ".jsonl").size(), 8u);
    ASSERT_EQ(wait_exit(spawn_sim({"merge", p("s0") + ".jsonl", p("s1") + ".jsonl", "--out", p("merged")})), 0);
    const auto whole = nlohmann::json::parse(std::ifstream(p("whole") + ".json"));
    const auto merged = nlohmann::json::parse(std::ifstream(p("merged") + ".json"));
    for (const char* k : {"tasks", "suites", "dimensions", "episodes"}) EXPECT_EQ(merged[k], whole[k]) << k;
    // a shard missing or given twice is refused
    EXPECT_EQ(wait_exit(spawn_sim({"merge", p("s0") + ".jsonl", "--out", p("bad")})), 1);
    EXPECT_EQ(wait_exit(spawn_sim({"merge", p("s0") + ".jsonl", p("s0") + ".jsonl", "--out", p("bad")})), 1);
    EXPECT_EQ(wait_exit(spawn_eval(p("x"), 2, {"--shard", "2/2"})), 1);  // K must be below N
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
