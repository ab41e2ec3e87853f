// test_sim_tasks: four suites mirroring LIBERO, layouts within their ranges, success predicates that can fail,
// and the scripted expert solving every task physically (state-only environment, no rendering).
#include "env.h"
#include "eval.h"
#include "expert.h"
#include "tasks.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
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

// goal_met's boundaries, with objects placed exactly: just inside the target's tolerance, at rest and released,
// is met; 1 mm outside, still moving, touching a finger, or resting on another object (the wrong surface) is not
TEST(SimTasks, GoalMetNearMisses) {
    const Task& t = find_task("goal_red_cube_plate");
    Env env(0);
    env.load(make_episode(t, 3).scene);
    const Object& cube = t.object("red_cube");
    const Object& plate = t.object("plate");
    const Pose q = env.object_pose("plate");
    const double support = q.pos[2] - plate.half_height() + plate.support_top();
    const double z = support + cube.half_height(), tol = plate.xy_tolerance();
    env.place_gripper({q.pos[0] - 0.2, q.pos[1], 0.3});  // well away
    auto on_plate = [&](double dx, Vec3 vel = {0, 0, 0}) {
        env.place_object("red_cube", {q.pos[0] + dx, q.pos[1], z}, vel);
        return goal_met(env, t, t.goals[0]);
    };
    EXPECT_TRUE(on_plate(0));
    EXPECT_TRUE(on_plate(tol - 0.001));
    EXPECT_FALSE(on_plate(tol + 0.001));
    EXPECT_TRUE(on_plate(-(tol - 0.001)));
    EXPECT_FALSE(on_plate(-(tol + 0.001)));
    EXPECT_FALSE(on_plate(0, {0.06, 0, 0}));  // still moving: rest means under 0.05 m/s
    EXPECT_TRUE(on_plate(0, {0.04, 0, 0}));
    // still touching a finger: the open gripper beside the cube, its left finger's inner face 1 mm into the
    // cube's side (finger at +0.045 m in y, 6 mm half-thick; cube half-side 2 cm); then 5 mm clear of it
    ASSERT_TRUE(on_plate(0));
    // (the finger's inner face sits at grip y + 0.039: 1 mm into the cube's +y face at cube y + 0.02)
    env.place_gripper({q.pos[0], q.pos[1] + 0.02 - 0.039 - 0.001, z - 0.01});
    EXPECT_TRUE(env.touches_gripper("red_cube"));
    EXPECT_FALSE(goal_met(env, t, t.goals[0]));
    env.place_gripper({q.pos[0], q.pos[1] + 0.02 - 0.039 + 0.005, z - 0.01});
    EXPECT_FALSE(env.touches_gripper("red_cube"));
    EXPECT_TRUE(goal_met(env, t, t.goals[0]));
    // resting on the wrong surface: on the blue cube, which stands on the plate; over the plate, but not on it
    env.place_gripper({q.pos[0] - 0.2, q.pos[1], 0.3});
    const Object& blue = t.object("blue_cube");
    env.place_object("blue_cube", {q.pos[0], q.pos[1], support + blue.half_height()});
    env.place_object("red_cube", {q.pos[0], q.pos[1], support + blue.support_top() + cube.half_height()});
    EXPECT_FALSE(goal_met(env, t, t.goals[0]));
    const Task& stack = find_task("goal_stack_red_on_blue");  // the same objects: this goal is met
    EXPECT_TRUE(goal_met(env, stack, stack.goals[0]));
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
        EXPECT_EQ(r.failure, "") << t.name;
        EXPECT_EQ(r.failed_goal, -1);
        EXPECT_FALSE(r.wrong_object) << t.name;
        EXPECT_LT(r.steps, t.max_steps);
        if (t.goals.size() > 1) {
            EXPECT_TRUE(first_goal_alone) << t.name;
        }
    }
}

// a demonstration that waits in place shows one observation labelled both "stay" and "go on": a policy imitating
// it stays for ever (docs/results.md). No step may be at rest: fingers settled, hand still and told to stay.
TEST(Expert, NeverWaitsInPlace) {
    for (const char* name : {"goal_red_cube_bowl", "long_red_bowl_blue_plate"}) {
        const Task& t = find_task(name);
        Env env(0);
        for (uint64_t seed : {0, 1, 2}) {
            ExpertPlanner expert(env, seed);
            std::vector<std::pair<Obs, Action>> steps;
            EpisodeResult r = run_episode(env, make_episode(t, 200 + seed), expert, 1,
                                          [&](const Obs& o, const Action& a) { steps.emplace_back(o, a); });
            ASSERT_TRUE(r.success) << name << " seed " << seed;
            int at_rest = 0;
            for (size_t i = 1; i < steps.size(); ++i) {
                const auto& [o, a] = steps[i];
                const Obs& before = steps[i - 1].first;
                bool fingers_still = std::abs(o.gripper[0] - before.gripper[0]) < 0.0005;
                bool hand_still = std::abs(o.ee_pos[2] - before.ee_pos[2]) < 0.001;
                bool told_to_stay = std::max({std::abs(a[0]), std::abs(a[1]), std::abs(a[2])}) < 0.005 &&
                                    a[6] == steps[i - 1].second[6];
                at_rest += fingers_still && hand_still && told_to_stay;
            }
            EXPECT_EQ(at_rest, 0) << name << " seed " << seed << ": steps waiting in place";
        }
    }
}

// runs the expert (of `expert_task`, the episode's own task unless given) until `stop` holds, then repeats `then`.
struct ExpertUntil : Planner {
    ExpertPlanner expert;
    const Env& env;
    std::function<bool(const Env&)> stop;
    Action then;
    const Task* expert_task = nullptr;
    bool stopped = false;
    ExpertUntil(const Env& e, std::function<bool(const Env&)> s, Action a, const Task* task = nullptr)
        : expert(e, 3), env(e), stop(std::move(s)), then(a), expert_task(task) {}
    void reset(const Episode& ep) override {
        Episode mine = ep;
        if (expert_task) mine.task = expert_task;
        expert.reset(mine);
        stopped = false;
    }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override {
        stopped = stopped || stop(env);
        return stopped ? std::vector<Action>{then} : expert.plan(obs, instruction);
    }
};

// `first` plans until `when` holds, then a fresh expert (another seed: another style) takes the episode over
struct Handover : Planner {
    Planner& first;
    ExpertPlanner second;
    const Env& env;
    std::function<bool(const Env&)> when;
    bool handed = false;
    std::vector<Action> after;  // the second expert's actions
    Handover(const Env& e, Planner& f, std::function<bool(const Env&)> w) : first(f), second(e, 9), env(e), when(std::move(w)) {}
    void reset(const Episode& ep) override {
        first.reset(ep);
        second.reset(ep);
        handed = false;
        after.clear();
    }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override {
        if (!handed && when(env)) second.take_over(), handed = true;
        if (!handed) return first.plan(obs, instruction);
        std::vector<Action> a = second.plan(obs, instruction);
        after.insert(after.end(), a.begin(), a.end());
        return a;
    }
};

// take_over goes on from the episode as it is: it keeps a lifted object closed in the fingers, lets go of a wrong
// object or of nothing before grasping, and skips a goal already met
TEST(Expert, TakesOverWhereverTheEpisodeIs) {
    const Task& t = find_task("goal_red_cube_plate");
    const Episode ep = make_episode(t, 21);
    Env env(0);
    env.load(ep.scene);
    const double rest_z = env.object_pose("red_cube").pos[2];
    auto held_up = [rest_z](const char* name) {
        return [name, rest_z](const Env& e) { return e.object_pose(name).pos[2] > rest_z + 0.03 && e.touches_gripper(name); };
    };
    const Action closed_still{0, 0, 0, 0, 0, 0, 1};
    Task other = t;
    other.goals = {{"blue_cube", "bowl"}};
    struct Case {
        std::string name;
        std::unique_ptr<Planner> first;
        std::function<bool(const Env&)> when;
        float first_grip;  // the taking-over expert's first gripper command: +1 keeps closed, -1 opens
    };
    Case cases[3];
    cases[0] = {"the goal's cube lifted", std::make_unique<ExpertPlanner>(env, 3), held_up("red_cube"), 1.f};
    cases[1] = {"closed on nothing", std::make_unique<ExpertUntil>(env, [](const Env&) { return true; }, closed_still),
                [](const Env& e) { return e.observe_state().gripper[0] > 0.037f; }, -1.f};
    cases[2] = {"another cube lifted", std::make_unique<ExpertUntil>(env, [](const Env&) { return false; }, closed_still, &other),
                held_up("blue_cube"), -1.f};
    for (auto& c : cases) {
        Handover h(env, *c.first, c.when);
        EpisodeResult r = run_episode(env, ep, h, 1);
        ASSERT_TRUE(h.handed) << c.name;
        EXPECT_TRUE(r.success) << c.name;
        ASSERT_FALSE(h.after.empty()) << c.name;
        EXPECT_EQ(h.after[0][6], c.first_grip) << c.name;
    }
    // long task, first goal met by another expert: the second goal's object next, the first left where it is
    const Task& lt = find_task("long_red_bowl_blue_plate");
    const Episode lep = make_episode(lt, 22);
    ExpertPlanner first(env, 4);
    const Goal g0 = lt.goals[0];
    Handover h(env, first, [&](const Env& e) { return goal_met(e, lt, g0); });
    bool first_object_touched_after = false;
    EpisodeResult r = run_episode(env, lep, h, 1, [&](const Obs&, const Action&) {
        first_object_touched_after = first_object_touched_after || (h.handed && env.touches_gripper(g0.object));
    });
    ASSERT_TRUE(h.handed);
    EXPECT_TRUE(r.success);
    EXPECT_FALSE(first_object_touched_after);
}

// the failure report names the first stage the goal never passed; each case stops the expert at another stage
TEST(SimTasks, FailureStageIsTheFirstStageTheGoalNeverPassed) {
    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 160;
    const Episode ep = make_episode(t, 7);
    Env env(0);
    env.load(ep.scene);
    const double rest_z = env.object_pose("red_cube").pos[2];
    auto held_above = [&](double dz) {
        return [&, dz](const Env& e) { return e.object_pose("red_cube").pos[2] > rest_z + dz && e.touches_gripper("red_cube"); };
    };
    auto over_plate = [&](const Env& e) {
        const Pose p = e.object_pose("red_cube"), q = e.object_pose("plate");
        return held_above(0.03)(e) && std::hypot(p.pos[0] - q.pos[0], p.pos[1] - q.pos[1]) < 0.5 * t.object("plate").xy_tolerance();
    };
    const Action open_still{0, 0, 0, 0, 0, 0, -1}, closed_still{0, 0, 0, 0, 0, 0, 1};
    struct Case {
        std::string name, failure;
        std::function<bool(const Env&)> stop;
        Action then;
    } cases[] = {
        {"never moves", "reach", [](const Env&) { return true; }, open_still},
        {"stops when the fingers are around the cube", "grasp",
         [&](const Env& e) {
             const auto g = e.observe_state().ee_pos;
             const Pose p = e.object_pose("red_cube");
             return std::hypot(g[0] - p.pos[0], g[1] - p.pos[1], g[2] - p.pos[2]) < 0.02;
         },
         open_still},
        {"drops the cube right after lifting it", "carry", held_above(0.05), open_still},
        {"holds the cube above the plate and never lets go", "place", over_plate, closed_still},
    };
    for (const auto& c : cases) {
        ExpertUntil planner(env, c.stop, c.then);
        EpisodeResult r = run_episode(env, ep, planner, 1);
        EXPECT_FALSE(r.success) << c.name;
        EXPECT_EQ(r.failure, c.failure) << c.name;
        EXPECT_EQ(r.failed_goal, 0) << c.name;
        EXPECT_FALSE(r.wrong_object) << c.name;
    }
    // the expert of another goal moves the blue cube: a wrong object, and the red cube never reached
    Task other = t;
    other.goals = {{"blue_cube", "bowl"}};
    ExpertUntil wrong(env, [](const Env&) { return false; }, open_still, &other);
    EpisodeResult r = run_episode(env, ep, wrong, 1);
    EXPECT_FALSE(r.success);
    EXPECT_TRUE(r.wrong_object);
    EXPECT_EQ(r.failed_goal, 0);
}

// long tasks: a failure in the second step is named by the second goal
TEST(SimTasks, FailureOfTheSecondStepNamesTheSecondGoal) {
    Task t = find_task("long_red_bowl_blue_plate");
    const Episode ep = make_episode(t, 11);
    Env env(0);
    ExpertUntil first_only(env, [&](const Env& e) { return goal_met(e, t, t.goals[0]); }, {0, 0, 0, 0, 0, 0, -1});
    EpisodeResult r = run_episode(env, ep, first_only, 1);
    EXPECT_FALSE(r.success);
    EXPECT_EQ(r.failed_goal, 1);
    EXPECT_EQ(r.failure, "reach");
}

std::vector<std::string> task_names() {
    std::vector<std::string> n;
    for (const auto& t : all_tasks()) n.push_back(t.name);
    return n;
}

INSTANTIATE_TEST_SUITE_P(AllTasks, ExpertOnTask, testing::ValuesIn(task_names()),
                         [](const auto& info) { return info.param; });

}  // namespace
