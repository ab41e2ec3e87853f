// test_sim_env: the MuJoCo tabletop is deterministic under a seed, renders upright images, and its
// end-effector controller does what LIBERO's 7-D action says.
#include "env.h"
#include "eval.h"
#include "expert.h"
#include "tasks.h"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using namespace lit::sim;

std::vector<Obs> rollout(const Episode& ep, int size) {
    Env env(size);
    ExpertPlanner expert(env, 3);
    std::vector<Obs> seen;
    run_episode(env, ep, expert, 1, [&](const Obs& o, const Action&) { seen.push_back(o); });
    return seen;
}

TEST(SimEnv, SameSeedGivesSameObservations) {
    Episode ep = make_episode(find_task("goal_red_cube_plate"), 7);
    std::vector<Obs> a = rollout(ep, 16), b = rollout(ep, 16);
    ASSERT_EQ(a.size(), b.size());
    ASSERT_GT(a.size(), 20u);
    for (size_t t = 0; t < a.size(); ++t) {
        ASSERT_EQ(a[t].agentview, b[t].agentview) << "step " << t;
        ASSERT_EQ(a[t].wrist, b[t].wrist) << "step " << t;
        ASSERT_EQ(a[t].state(), b[t].state()) << "step " << t;
    }
}

TEST(SimEnv, DifferentSeedsGiveDifferentLayouts) {
    const Task& t = find_task("goal_red_cube_plate");
    Episode a = make_episode(t, 1), b = make_episode(t, 2);
    EXPECT_NE(a.scene.objects[0].x, b.scene.objects[0].x);
    Env env(16);
    env.load(a.scene);
    Obs oa = env.observe();
    env.load(b.scene);
    EXPECT_NE(oa.agentview, env.observe().agentview);
}

TEST(SimEnv, ImagesAreUprightWallAboveTable) {
    Env env(32);
    env.load(make_episode(find_task("goal_red_cube_plate"), 0).scene);
    Obs o = env.observe();
    // the wall is grey (r ~ b), the table brown (r well above b); the wall must be in the top rows
    auto red_minus_blue = [&](int y0, int y1) {
        double s = 0;
        for (int y = y0; y < y1; ++y)
            for (int x = 0; x < 32; ++x) s += o.agentview[(y * 32 + x) * 3] - o.agentview[(y * 32 + x) * 3 + 2];
        return s / ((y1 - y0) * 32);
    };
    EXPECT_LT(red_minus_blue(0, 4), 15);
    EXPECT_GT(red_minus_blue(28, 32), 40);
}

TEST(SimEnv, ControllerFollowsDeltaActions) {
    Env env(0);
    Scene s;
    env.load(s);
    Obs start = env.observe_state();
    EXPECT_NEAR(start.ee_pos[0], s.ee_start[0], 0.01);
    EXPECT_NEAR(start.ee_pos[2], s.ee_start[2], 0.01);
    for (int i = 0; i < 6; ++i) env.step({0.4f, 0, 0, 0, 0, 0, -1});  // 2 cm per step along +x
    for (int i = 0; i < 4; ++i) env.step({0, 0, 0, 0, 0, 0, -1});
    Obs moved = env.observe_state();
    EXPECT_NEAR(moved.ee_pos[0] - start.ee_pos[0], 0.12, 0.015);
    EXPECT_NEAR(moved.ee_pos[1], start.ee_pos[1], 0.005);
    EXPECT_NEAR(moved.ee_pos[2], start.ee_pos[2], 0.01);
    EXPECT_LT(moved.gripper[0], 0.002);
    for (int i = 0; i < 4; ++i) env.step({0, 0, 0, 0, 0, 0.5f, 1});  // 0.25 rad per step about z, close
    for (int i = 0; i < 4; ++i) env.step({0, 0, 0, 0, 0, 0, 1});
    Obs turned = env.observe_state();
    EXPECT_NEAR(turned.ee_ori[2] - moved.ee_ori[2], 1.0, 0.05);
    EXPECT_NEAR(std::hypot(turned.ee_ori[0], turned.ee_ori[1]), 0.0, 0.02);
    EXPECT_GT(turned.gripper[0], 0.035);  // closed on nothing
    EXPECT_GT(turned.gripper[1], 0.035);
}

TEST(SimEnv, WorkspaceKeepsTheGripperAboveTheTable) {
    Env env(0);
    env.load(Scene{});
    for (int i = 0; i < 30; ++i) env.step({0, 0, -1, 0, 0, 0, -1});
    EXPECT_GT(env.observe_state().ee_pos[2], 0.0);
    EXPECT_LT(env.observe_state().ee_pos[2], 0.03);
}

}  // namespace
