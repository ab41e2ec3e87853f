// test_sim_intervene: the counterfactual interventions (paper Fig. 5) change one thing each, and the paths and
// distances the tool reports are those of the rollouts, checked with the scripted expert (which reads the
// simulator's state, never the cameras: blurring the agentview cannot move it).
#include "expert.h"
#include "intervene.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <set>

namespace {

using namespace lit::sim;

std::set<std::string> names(const std::vector<Object>& objects) {
    std::set<std::string> n;
    for (const auto& o : objects) n.insert(o.name);
    return n;
}

TEST(SimIntervene, EachInterventionChangesOneThing) {
    const Task& t = find_task("goal_red_cube_plate");
    const auto iv = interventions(t, 5);
    ASSERT_EQ(iv.size(), 4u);
    const Episode& clean = iv[0].ep;
    EXPECT_EQ(iv[0].name, "clean");
    EXPECT_EQ(clean.instruction, t.instruction);
    // distractor: the same scene and one object more
    EXPECT_EQ(iv[1].name, "distractor");
    ASSERT_EQ(iv[1].ep.scene.objects.size(), clean.scene.objects.size() + 1);
    EXPECT_EQ(iv[1].ep.scene.objects.back().name, "distractor_0");
    EXPECT_EQ(iv[1].ep.instruction, clean.instruction);
    // blur: the scene as it is, the agentview corrupted
    EXPECT_EQ(iv[2].name, "blur");
    EXPECT_TRUE(clean.noise.kind.empty());
    EXPECT_EQ(iv[2].ep.noise.kind, "gaussian");
    EXPECT_EQ(iv[2].ep.scene.objects.size(), clean.scene.objects.size());
    // goal: another task on the same objects and layout, its own instruction and goals
    EXPECT_EQ(iv[3].name, "goal");
    EXPECT_NE(iv[3].ep.task, &t);
    EXPECT_EQ(names(iv[3].ep.task->objects), names(t.objects));
    EXPECT_EQ(iv[3].ep.instruction, iv[3].ep.task->instruction);
    EXPECT_NE(iv[3].ep.instruction, t.instruction);
    for (size_t k = 0; k < clean.scene.objects.size(); ++k) {
        EXPECT_EQ(iv[3].ep.scene.objects[k].x, clean.scene.objects[k].x);
        EXPECT_EQ(iv[3].ep.scene.objects[k].y, clean.scene.objects[k].y);
    }
    // a task no other task shares its objects with gets no goal intervention
    for (const Task& u : all_tasks()) {
        bool shared = false;
        for (const Task& v : all_tasks()) shared |= &u != &v && names(u.objects) == names(v.objects);
        EXPECT_EQ(interventions(u, 1).size(), shared ? 4u : 3u) << u.name;
    }
}

TEST(SimIntervene, TrajectoryDistanceHoldsTheShorterPathAtItsEnd) {
    Trajectory a{"a", "", {}, {{0, 0, 0}, {1, 0, 0}}}, b{"b", "", {}, {{0, 0, 0}, {1, 0, 0}, {1, 3, 4}}};
    EXPECT_DOUBLE_EQ(trajectory_distance(a, a), 0.0);
    EXPECT_NEAR(trajectory_distance(a, b), 5.0 / 3.0, 1e-9);  // 0, 0, then |(1,0,0) - (1,3,4)| = 5
    EXPECT_NEAR(trajectory_distance(b, a), 5.0 / 3.0, 1e-9);
}

TEST(SimIntervene, TheExpertIgnoresTheBlurAndFollowsTheNewGoal) {
    const Task& t = find_task("goal_red_cube_plate");
    Env env(16);
    ExpertPlanner expert(env, 0);
    const auto runs = intervene(env, t, 5, expert, 1);
    ASSERT_EQ(runs.size(), 4u);
    for (const auto& r : runs) {
        EXPECT_TRUE(r.result.success) << r.name;
        EXPECT_EQ(int(r.grip.size()), r.result.steps) << r.name;  // one grip point per control step
        EXPECT_EQ(r.grip.front(), runs[0].grip.front()) << r.name;  // every run starts where the clean one does
    }
    EXPECT_EQ(runs[2].grip, runs[0].grip);  // blur: the same path, step for step
    EXPECT_DOUBLE_EQ(trajectory_distance(runs[2], runs[0]), 0.0);
    EXPECT_GT(trajectory_distance(runs[3], runs[0]), 0.02);  // another target: another path
    const std::string png = (std::filesystem::temp_directory_path() / ("lit_intervene_" + std::to_string(::getpid()) + ".png")).string();
    plot_trajectories(runs, png);
    const cv::Mat img = cv::imread(png);
    std::filesystem::remove(png);
    ASSERT_FALSE(img.empty());
    EXPECT_GT(img.cols, img.rows);  // two panels side by side
}

}  // namespace
