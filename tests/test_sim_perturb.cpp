// test_sim_perturb: the manifest is deterministic and complete, and each of the seven dimensions changes what
// it claims (and, where it matters, nothing else).
#include "env.h"
#include "perturb.h"
#include "tasks.h"

#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <regex>

namespace {

using namespace lit::sim;

constexpr int size = 24;

std::vector<Instance> instances(const std::string& dimension, const std::string& task = "spatial_left_cube_plate") {
    std::vector<Instance> out;
    for (auto& i : make_manifest({&find_task(task)}, 2, 5))
        if (i.dimension == dimension) out.push_back(i);
    return out;
}

double mean_abs_diff(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
    double s = 0;
    for (size_t i = 0; i < a.size(); ++i) s += std::abs(int(a[i]) - int(b[i]));
    return s / a.size();
}

// the scene an instance perturbs.
Scene nominal_scene(const Instance& inst) { return make_episode(find_task(inst.task), inst.seed).scene; }

// first observation of the nominal episode and of the perturbed one (sensor noise applied as the loop does).
std::pair<Obs, Obs> first_frames(Env& env, const Instance& inst) {
    env.load(nominal_scene(inst));
    Obs nominal = env.observe();
    Episode ep = instantiate(inst);
    env.load(ep.scene);
    Obs perturbed = env.observe();
    corrupt(ep.noise, perturbed.agentview, size);
    return {nominal, perturbed};
}

// the physical state (every joint's position and velocity: robot and objects) a scene starts in.
std::vector<float> start_state(Env& env, const Scene& scene) {
    env.load(scene);
    return env.full_state();
}

TEST(SimPerturb, ManifestIsDeterministicAndComplete) {
    auto tasks = suite_tasks("goal");
    auto a = make_manifest(tasks, 2, 11), b = make_manifest(tasks, 2, 11), c = make_manifest(tasks, 2, 12);
    EXPECT_EQ(a.size(), 7u * 5 * tasks.size() * 2);
    EXPECT_EQ(manifest_to_json(a, 11), manifest_to_json(b, 11));
    EXPECT_NE(manifest_to_json(a, 11)["instances"], manifest_to_json(c, 12)["instances"]);
    auto back = manifest_from_json(manifest_to_json(a, 11));
    ASSERT_EQ(back.size(), a.size());
    for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(back[i].id, a[i].id);
        EXPECT_EQ(back[i].params, a[i].params);
        EXPECT_EQ(instantiate(back[i]).instruction, instantiate(a[i]).instruction);
    }
    std::set<std::string> dims;
    for (const auto& p : perturbations()) dims.insert(p->name());
    EXPECT_EQ(dims, (std::set<std::string>{"camera", "robot_init", "language", "lighting", "background", "sensor_noise",
                                           "layout"}));
}

TEST(SimPerturb, CameraMovesOnlyTheAgentview) {
    Env env(size);
    int cam = -1;
    for (const auto& inst : instances("camera")) {
        auto [nominal, perturbed] = first_frames(env, inst);
        cam = mj_name2id(env.model(), mjOBJ_CAMERA, "agentview");
        Scene s = nominal_scene(inst);
        Vec3 pos, x, y;
        camera_pose(s.agentview, pos, x, y);
        const double* moved = env.model()->cam_pos + 3 * cam;
        double shift = std::hypot(moved[0] - pos[0], moved[1] - pos[1], moved[2] - pos[2]);
        if (inst.params["kind"] != "turn") {
            EXPECT_GT(shift, 0.01) << inst.id;
        } else {
            // a turn rotates in place: same position; the yaw turns the view's heading about the world's z, the
            // pitch then tilts it in its vertical plane, so heading and elevation change by exactly those angles
            EXPECT_LT(shift, 1e-6) << inst.id;
            const double* r = env.model()->cam_mat0 + 9 * cam;  // columns: the camera's x, y, z axes in the world
            const Vec3 forward = {-r[2], -r[5], -r[8]};          // a MuJoCo camera looks along -z
            const Vec3 nominal_forward = {y[1] * x[2] - y[2] * x[1], y[2] * x[0] - y[0] * x[2], y[0] * x[1] - y[1] * x[0]};  // y x x
            auto heading = [](const Vec3& f) { return std::atan2(f[1], f[0]) * 180 / M_PI; };
            auto elevation = [](const Vec3& f) { return std::asin(f[2] / std::hypot(f[0], f[1], f[2])) * 180 / M_PI; };
            EXPECT_NEAR(std::remainder(heading(forward) - heading(nominal_forward), 360.0), inst.params["yaw"].get<double>(), 1e-3) << inst.id;
            EXPECT_NEAR(elevation(forward) - elevation(nominal_forward), inst.params["pitch"].get<double>(), 1e-3) << inst.id;
        }
        EXPECT_GT(mean_abs_diff(nominal.agentview, perturbed.agentview), 1.0) << inst.id;
        EXPECT_EQ(nominal.wrist, perturbed.wrist) << inst.id;
        EXPECT_EQ(start_state(env, nominal_scene(inst)), start_state(env, instantiate(inst).scene)) << inst.id;
    }
}

TEST(SimPerturb, RobotInitMovesTheStartPoseByTheLevel) {
    Env env(0);
    for (const auto& inst : instances("robot_init")) {
        env.load(nominal_scene(inst));
        Obs nominal = env.observe_state();
        env.load(instantiate(inst).scene);
        Obs moved = env.observe_state();
        double d = std::hypot(moved.ee_pos[0] - nominal.ee_pos[0], moved.ee_pos[1] - nominal.ee_pos[1],
                              moved.ee_pos[2] - nominal.ee_pos[2]);
        double dyaw = std::abs(moved.ee_ori[2] - nominal.ee_ori[2]);
        EXPECT_NEAR(inst.params["norm"].get<double>(), 0.1 * inst.level, 1e-12);
        EXPECT_GT(d / 0.3 + dyaw, 0.02 * inst.level) << inst.id;  // clamping keeps most of the displacement
        EXPECT_LT(d, 0.3 * 0.1 * inst.level + 0.01) << inst.id;
    }
}

TEST(SimPerturb, LanguageRewritesKeepTheTaskWords) {
    for (const std::string task : {"spatial_left_cube_plate", "long_red_bowl_blue_plate"}) {
        const Task& t = find_task(task);
        for (const auto& inst : instances("language", task)) {
            std::string s = instantiate(inst).instruction;
            EXPECT_NE(s, t.instruction) << inst.id;
            for (const char* w : {"left", "red", "blue"}) {  // where and which colour are never rewritten
                std::regex word(std::string("\\b") + w + "\\b");
                if (std::regex_search(t.instruction, word)) {
                    EXPECT_TRUE(std::regex_search(s, word)) << s;
                }
            }
            if (inst.level >= 4) {
                EXPECT_GT(s.size(), t.instruction.size() + 20) << s;  // padded
            }
            EXPECT_EQ(to_mjcf(instantiate(inst).scene), to_mjcf(nominal_scene(inst))) << inst.id;  // words only
        }
    }
}

TEST(SimPerturb, LightingChangesPixelsNotLayout) {
    Env env(size);
    for (const auto& inst : instances("lighting")) {
        auto [nominal, perturbed] = first_frames(env, inst);
        EXPECT_GT(mean_abs_diff(nominal.agentview, perturbed.agentview), 1.0) << inst.id;
        EXPECT_EQ(nominal.state(), perturbed.state()) << inst.id;
        EXPECT_EQ(start_state(env, nominal_scene(inst)), start_state(env, instantiate(inst).scene)) << inst.id;
    }
}

TEST(SimPerturb, BackgroundSwapsTableAndWallTextures) {
    Env env(size);
    for (const auto& inst : instances("background")) {
        auto [nominal, perturbed] = first_frames(env, inst);
        EXPECT_GT(mean_abs_diff(nominal.agentview, perturbed.agentview), 1.0) << inst.id;
        Scene s = instantiate(inst).scene, n;
        EXPECT_NE(s.table.rgb1, n.table.rgb1);
        EXPECT_EQ(s.wall.rgb1 != n.wall.rgb1, inst.level >= 3) << inst.id;
        EXPECT_EQ(start_state(env, nominal_scene(inst)), start_state(env, s)) << inst.id;  // objects where they were
    }
}

TEST(SimPerturb, SensorNoiseCorruptsAgentviewOnly) {
    Env env(size);
    std::set<std::string> kinds;
    for (const std::string task : {"spatial_left_cube_plate", "goal_red_cube_plate", "object_green_cube_bowl"})
        for (const auto& inst : instances("sensor_noise", task)) {
            auto [nominal, perturbed] = first_frames(env, inst);
            EXPECT_GT(mean_abs_diff(nominal.agentview, perturbed.agentview), 0.5) << inst.id;
            EXPECT_EQ(nominal.wrist, perturbed.wrist) << inst.id;
            kinds.insert(inst.params["kind"]);
        }
    EXPECT_GE(kinds.size(), 4u);
}

TEST(SimPerturb, StrongerNoiseDeviatesMore) {
    Env env(size);
    env.load(make_episode(find_task("goal_red_cube_plate"), 0).scene);
    const Obs clean = env.observe();
    for (const char* kind : {"motion", "gaussian", "zoom", "fog", "glass"}) {
        auto weak = clean.agentview, strong = clean.agentview;
        corrupt({kind, 1, 9}, weak, size);
        corrupt({kind, 5, 9}, strong, size);
        EXPECT_GT(mean_abs_diff(clean.agentview, strong), mean_abs_diff(clean.agentview, weak)) << kind;
    }
}

// the strength of an instance, per dimension and kind, in the units its sample() draws
double strength(const std::string& dimension, const nlohmann::json& p) {
    auto v = [&](const char* k) { return std::abs(p[k].get<double>()); };
    if (dimension == "camera")
        return p["kind"] == "orbit" ? v("azimuth") + v("elevation")
               : p["kind"] == "distance" ? v("distance_scale") - 1 : v("yaw") + v("pitch");
    if (dimension == "robot_init") return v("norm");
    if (dimension == "lighting") {
        const Light nominal;
        if (p["kind"] == "intensity") return std::abs(p["ambient"].get<double>() - nominal.ambient);
        if (p["kind"] == "colour") {
            double d = 0;
            for (int i = 0; i < 3; ++i) d += std::abs(p["diffuse"][i].get<double>() - nominal.diffuse[i]);
            return d;
        }
        // direction and shadow: the light's tilt from straight down, plus (shadow) the ambient light taken away
        return std::acos(-p["dir"][2].get<double>()) + (p["kind"] == "shadow" ? nominal.ambient - v("ambient") : 0);
    }
    if (dimension == "background") return p["table"]["marks"].get<double>() + (p.contains("wall") ? 1 : 0);
    if (dimension == "layout") return p["distractors"].get<int>() + v("jitter");  // 1, 1, 2, 2, 3 extra objects
    return 0;
}

// each level is stronger than the one below: the same random draws at level L + 1 give a larger strength
// (layout's distractor count steps every other level, so it may only stay equal there)
TEST(SimPerturb, EachLevelIsStrongerThanTheOneBelow) {
    for (const char* dim : {"camera", "robot_init", "lighting", "background", "layout"}) {
        const Perturbation& pert = perturbation(dim);
        std::set<std::string> kinds;
        for (uint64_t seed = 0; seed < 40; ++seed) {
            double below = -1;
            std::string kind;
            for (int level = 1; level <= 5; ++level) {
                Rng rng(seed);
                const nlohmann::json p = pert.sample(level, rng);
                const std::string k = p.contains("kind") ? p["kind"].get<std::string>() : "";
                if (level > 1) {
                    ASSERT_EQ(k, kind) << dim << " seed " << seed;  // same draws, same kind
                }
                kind = k;
                kinds.insert(k);
                const double now = strength(dim, p);
                const double step = k == "distractors" ? 0 : 1e-9;  // the distractor count steps every other level
                EXPECT_GT(now + 1e-12, below + step) << dim << " " << k << " seed " << seed << " level " << level << ": " << p;
                below = now;
            }
        }
        if (std::string(dim) == "camera" || std::string(dim) == "lighting") {
            EXPECT_GE(kinds.size(), 3u) << dim;  // the kinds were all exercised
        }
    }
}

TEST(SimPerturb, LayoutAddsDistractorsOrJittersPlacement) {
    for (const auto& inst : instances("layout")) {
        const Task& t = find_task(inst.task);
        Scene nominal = make_episode(t, inst.seed).scene, s = instantiate(inst).scene;
        int distractors = inst.params["distractors"];
        if (distractors > 0) {
            EXPECT_EQ(s.objects.size(), t.objects.size() + distractors) << inst.id;
            for (size_t i = t.objects.size(); i < s.objects.size(); ++i)
                for (size_t j = 0; j < i; ++j)
                    EXPECT_GT(std::hypot(s.objects[i].x - s.objects[j].x, s.objects[i].y - s.objects[j].y),
                              s.objects[i].size + s.objects[j].size);
        } else {
            double moved = 0;
            for (size_t i = 0; i < t.objects.size(); ++i)
                moved += std::hypot(s.objects[i].x - nominal.objects[i].x, s.objects[i].y - nominal.objects[i].y);
            EXPECT_GT(moved, 0.01) << inst.id;
        }
    }
}

}  // namespace
