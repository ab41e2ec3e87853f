// test_sim_tasks: four suites mirroring LIBERO, layouts within their ranges, success predicates that can fail,
// and the scripted expert solving every task physically (state-only environment, no rendering).
#include "env.h"
#include "eval.h"
#include "expert.h"
#include "tasks.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

namespace {

using namespace lit::sim;

TEST(SimTasks, FourSuitesWithSeveralTasksEach) {
    std::map<std::string, int> limit = {{"spatial", 220}, {"object", 280}, {"goal", 300}, {"long", 520}};
    std::set<std::string> names, instructions;
    for (const auto& s : suite_names()) {
        auto tasks = suite_tasks(s);
        EXPECT_GE(tasks.size(), 3u) << s;
        for (const Task* t : tasks) {
            EXPECT_EQ(t->max_steps, limit.at(s)) << t->name;
            EXPECT_EQ(t->goals.size(), s == "long" ? 2u : 1u) << t->name;
            names.insert(t->name);
            instructions.insert(t->instruction);
            for (const Goal& g : t->goals) EXPECT_TRUE(t->object(g.object).movable()) << t->name;
        }
    }
    EXPECT_EQ(names.size(), all_tasks().size());
    EXPECT_EQ(instructions.size(), all_tasks().size());
    EXPECT_THROW(suite_tasks("nope"), std::runtime_error);
}

TEST(SimTasks, LayoutsStayInTheirRegionsWithoutOverlap) {
    for (const auto& t : all_tasks())
        for (uint64_t seed = 0; seed < 20; ++seed) {
            Scene s = sample_scene(t, seed);
            ASSERT_EQ(s.objects.size(), t.objects.size());
            for (size_t i = 0; i < s.objects.size(); ++i) {
                EXPECT_LE(std::abs(s.objects[i].x - t.objects[i].x), t.spread[i][0] + 1e-9) << t.name;
                EXPECT_LE(std::abs(s.objects[i].y - t.objects[i].y), t.spread[i][1] + 1e-9) << t.name;
                for (size_t j = 0; j < i; ++j)
                    EXPECT_GT(std::hypot(s.objects[i].x - s.objects[j].x, s.objects[i].y - s.objects[j].y),
                              s.objects[i].size + s.objects[j].size)
                        << t.name << " seed " << seed;
            }
        }
}

TEST(SimTasks, DoingNothingDoesNotSucceed) {
    Env env(0);
    for (const auto& t : all_tasks()) {
        env.load(make_episode(t, 0).scene);
        for (int i = 0; i < 10; ++i) env.step({0, 0, 0, 0, 0, 0, -1});
        EXPECT_FALSE(success(env, t)) << t.name;
    }
}

class ExpertOnTask : public testing::TestWithParam<std::string> {};

TEST_P(ExpertOnTask, SucceedsOnSeveralSeeds) {
    const Task& t = find_task(GetParam());
    Env env(0);
    for (uint64_t seed : {0, 1, 2}) {
        ExpertPlanner expert(env, seed);
        bool first_goal_alone = false;  // long tasks: the first goal alone must not count as success
        EpisodeResult r = run_episode(env, make_episode(t, 100 + seed), expert, 1, [&](const Obs&, const Action&) {
            if (t.goals.size() > 1 && goal_met(env, t, t.goals[0]) && !success(env, t)) first_goal_alone = true;
        });
        EXPECT_TRUE(r.success) << t.name << " seed " << seed;
        EXPECT_LT(r.steps, t.max_steps);
        if (t.goals.size() > 1) {
            EXPECT_TRUE(first_goal_alone) << t.name;
        }
    }
}

std::vector<std::string> task_names() {
    std::vector<std::string> n;
    for (const auto& t : all_tasks()) n.push_back(t.name);
    return n;
}

INSTANTIATE_TEST_SUITE_P(AllTasks, ExpertOnTask, testing::ValuesIn(task_names()),
                         [](const auto& info) { return info.param; });

}  // namespace
