#include "tasks.h"

#include <cmath>
#include <stdexcept>

namespace lit::sim {

namespace {

// a placed object counts as on its target when its bottom is this close to the support and it moves this slowly.
constexpr double rest_height_tol = 0.015, rest_speed = 0.05;

const std::array<float, 3> red = {0.8f, 0.12f, 0.1f}, blue = {0.12f, 0.25f, 0.8f}, green = {0.15f, 0.6f, 0.2f},
                           yellow = {0.9f, 0.78f, 0.1f}, orange = {0.95f, 0.45f, 0.1f}, white = {0.92f, 0.92f, 0.9f},
                           grey_blue = {0.55f, 0.65f, 0.75f};

Object cube(const std::string& name, std::array<float, 3> rgb, double x, double y, bool checker = false) {
    return {name, Shape::cube, rgb, 0.02, x, y, 0, checker};
}
Object cylinder(const std::string& name, std::array<float, 3> rgb, double x, double y) {
    return {name, Shape::cylinder, rgb, 0.02, x, y, 0, false};
}
Object plate(double x, double y) { return {"plate", Shape::plate, white, 0.065, x, y, 0, false}; }
Object bowl(double x, double y) { return {"bowl", Shape::bowl, grey_blue, 0.075, x, y, 0, false}; }

Task task(std::string suite, std::string name, std::string instruction, std::vector<Object> objects,
          std::vector<Goal> goals, int max_steps) {
    Task t{std::move(suite), std::move(name), std::move(instruction), std::move(objects), {}, std::move(goals), max_steps};
    for (const auto& o : t.objects) t.spread.push_back(o.movable() ? std::array<double, 2>{0.03, 0.03} : std::array<double, 2>{0.02, 0.02});
    return t;
}

// step limits as openpi uses for LIBERO: spatial 220, object 280, goal 300, long 520.
// positions are named as the agentview camera (at +x, looking towards the robot) sees them:
// left = -y, right = +y, front = +x, back = -x.
std::vector<Task> build_tasks() {
    std::vector<Task> t;
    // spatial: two identical red cubes, a plate and a bowl; the cube is named by where it is
    t.push_back(task("spatial", "spatial_left_cube_plate", "pick up the red cube on the left and place it on the plate",
                     {cube("red_cube_a", red, 0.05, -0.16), cube("red_cube_b", red, 0.05, 0.02), plate(-0.14, 0.17),
                      bowl(-0.15, -0.1)},
                     {{"red_cube_a", "plate"}}, 220));
    t.push_back(task("spatial", "spatial_front_cube_bowl", "pick up the red cube at the front and place it in the bowl",
                     {cube("red_cube_a", red, 0.13, 0.02), cube("red_cube_b", red, -0.07, 0.08), bowl(0.0, -0.17),
                      plate(-0.12, 0.22)},
                     {{"red_cube_a", "bowl"}}, 220));
    t.push_back(task("spatial", "spatial_cube_next_to_plate_bowl",
                     "pick up the red cube next to the plate and place it in the bowl",
                     {cube("red_cube_a", red, -0.02, 0.16), cube("red_cube_b", red, 0.1, -0.08), plate(-0.16, 0.16),
                      bowl(-0.12, -0.13)},
                     {{"red_cube_a", "bowl"}}, 220));
    t.push_back(task("spatial", "spatial_right_cube_plate", "pick up the red cube on the right and place it on the plate",
                     {cube("red_cube_a", red, 0.1, 0.12), cube("red_cube_b", red, -0.04, -0.12), plate(-0.15, 0.08),
                      bowl(0.08, -0.2)},
                     {{"red_cube_a", "plate"}}, 220));
    // object: the same bowl and four different objects; each task asks for another one
    std::vector<Object> objs = {cylinder("yellow_cylinder", yellow, 0.08, -0.15), cube("green_cube", green, 0.09, 0.05),
                                cube("checkered_blue_cube", blue, -0.03, -0.2, true),
                                cylinder("orange_cylinder", orange, -0.01, 0.18), bowl(-0.15, 0.0)};
    for (const auto& [obj, words] : std::vector<std::pair<std::string, std::string>>{
             {"yellow_cylinder", "yellow cylinder"}, {"green_cube", "green cube"},
             {"checkered_blue_cube", "checkered blue cube"}, {"orange_cylinder", "orange cylinder"}})
        t.push_back(task("object", "object_" + obj + "_bowl", "pick up the " + words + " and place it in the bowl", objs,
                         {{obj, "bowl"}}, 280));
    // goal: one layout, four goals
    std::vector<Object> layout = {cube("red_cube", red, 0.05, -0.12), cube("blue_cube", blue, 0.09, 0.08),
                                  cylinder("yellow_cylinder", yellow, -0.04, 0.21), plate(-0.15, -0.15), bowl(-0.12, 0.06)};
    t.push_back(task("goal", "goal_red_cube_plate", "put the red cube on the plate", layout, {{"red_cube", "plate"}}, 300));
    t.push_back(task("goal", "goal_red_cube_bowl", "put the red cube in the bowl", layout, {{"red_cube", "bowl"}}, 300));
    t.push_back(task("goal", "goal_cylinder_plate", "put the yellow cylinder on the plate", layout,
                     {{"yellow_cylinder", "plate"}}, 300));
    t.push_back(task("goal", "goal_stack_red_on_blue", "stack the red cube on the blue cube", layout,
                     {{"red_cube", "blue_cube"}}, 300));
    // long: two steps in one instruction
    std::vector<Object> wide = layout;
    wide.push_back(cube("green_cube", green, 0.16, -0.02));
    t.push_back(task("long", "long_red_bowl_blue_plate", "put the red cube in the bowl and then put the blue cube on the plate",
                     wide, {{"red_cube", "bowl"}, {"blue_cube", "plate"}}, 520));
    t.push_back(task("long", "long_cylinder_plate_red_bowl",
                     "put the yellow cylinder on the plate and then put the red cube in the bowl", wide,
                     {{"yellow_cylinder", "plate"}, {"red_cube", "bowl"}}, 520));
    t.push_back(task("long", "long_stack_blue_cylinder_bowl",
                     "stack the blue cube on the red cube and then put the yellow cylinder in the bowl", wide,
                     {{"blue_cube", "red_cube"}, {"yellow_cylinder", "bowl"}}, 520));
    t.push_back(task("long", "long_green_plate_blue_bowl",
                     "put the green cube on the plate and then put the blue cube in the bowl", wide,
                     {{"green_cube", "plate"}, {"blue_cube", "bowl"}}, 520));
    return t;
}

double footprint(const Object& o) { return o.movable() ? o.size * 1.5 : o.size; }

}  // namespace

double Rng::normal() {
    double u1 = uniform(1e-12, 1), u2 = uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
}

const Object& Task::object(const std::string& n) const {
    for (const auto& o : objects)
        if (o.name == n) return o;
    throw std::runtime_error("task " + name + " has no object " + n);
}

const std::vector<Task>& all_tasks() {
    static const std::vector<Task> tasks = build_tasks();
    return tasks;
}

const std::vector<std::string>& suite_names() {
    static const std::vector<std::string> names = {"spatial", "object", "goal", "long"};
    return names;
}

std::vector<const Task*> suite_tasks(const std::string& suite) {
    std::vector<const Task*> out;
    for (const auto& t : all_tasks())
        if (suite == "all" || t.suite == suite) out.push_back(&t);
    if (out.empty()) throw std::runtime_error("unknown suite " + suite + " (spatial, object, goal, long, all)");
    return out;
}

const Task& find_task(const std::string& name) {
    for (const auto& t : all_tasks())
        if (t.name == name) return t;
    throw std::runtime_error("unknown task " + name);
}

bool place_free(Object& obj, const std::vector<Object>& placed, double cx, double cy, double dx, double dy, Rng& rng) {
    for (int attempt = 0; attempt < 200; ++attempt) {
        obj.x = cx + rng.uniform(-dx, dx);
        obj.y = cy + rng.uniform(-dy, dy);
        bool clear = std::abs(obj.x) < table_half_x - 0.05 && std::abs(obj.y) < table_half_y - 0.05;
        for (const auto& p : placed)
            clear = clear && std::hypot(obj.x - p.x, obj.y - p.y) > footprint(obj) + footprint(p) + 0.015;
        if (clear) return true;
    }
    return false;
}

Scene sample_scene(const Task& t, uint64_t seed, double jitter) {
    Rng rng(seed);
    Scene s;
    for (size_t i = 0; i < t.objects.size(); ++i) {
        Object o = t.objects[i];
        if (!place_free(o, s.objects, t.objects[i].x, t.objects[i].y, t.spread[i][0] * jitter, t.spread[i][1] * jitter, rng))
            place_free(o, s.objects, t.objects[i].x, t.objects[i].y, 0, 0, rng);  // the region centre never overlaps
        if (o.shape == Shape::cube) o.yaw = rng.uniform(-0.4, 0.4);
        s.objects.push_back(o);
    }
    s.ee_start = {s.ee_start[0] + rng.uniform(-0.03, 0.03), s.ee_start[1] + rng.uniform(-0.05, 0.05),
                  s.ee_start[2] + rng.uniform(-0.03, 0.03)};
    s.ee_yaw_start = rng.uniform(-0.2, 0.2);
    return s;
}

Episode make_episode(const Task& t, uint64_t seed) {
    Episode ep;
    ep.task = &t;
    ep.seed = seed;
    ep.scene = sample_scene(t, seed);
    ep.instruction = t.instruction;
    return ep;
}

bool goal_met(const Env& env, const Task& t, const Goal& g) {
    const Object& obj = t.object(g.object);
    const Object& target = t.object(g.target);
    Pose p = env.object_pose(g.object), q = env.object_pose(g.target);
    double bottom = p.pos[2] - obj.half_height(), support = q.pos[2] - target.half_height() + target.support_top();
    return std::hypot(p.pos[0] - q.pos[0], p.pos[1] - q.pos[1]) < target.xy_tolerance() &&
           std::abs(bottom - support) < rest_height_tol && env.object_speed(g.object) < rest_speed &&
           !env.touches_gripper(g.object);
}

bool success(const Env& env, const Task& t) {
    for (const auto& g : t.goals)
        if (!goal_met(env, t, g)) return false;
    return true;
}

GoalProgress::GoalProgress(const Env& env, const Episode& ep) : task_(ep.task), stage_(ep.task->goals.size(), none) {
    for (const auto& o : ep.scene.objects) {
        rest_z_[o.name] = env.object_pose(o.name).pos[2];
        bool moved = false;
        for (const auto& g : task_->goals) moved |= g.object == o.name;
        if (!moved) others_.push_back(o.name);
    }
}

bool GoalProgress::held_up(const Env& env, const std::string& name) const {
    return env.object_pose(name).pos[2] > rest_z_.at(name) + lift_height && env.touches_gripper(name);
}

void GoalProgress::update(const Env& env) {
    const auto grip = env.observe_state().ee_pos;
    for (size_t i = 0; i < stage_.size(); ++i) {
        const Goal& g = task_->goals[i];
        const Pose p = env.object_pose(g.object);
        Stage now = none;
        if (goal_met(env, *task_, g)) now = met;
        else if (held_up(env, g.object)) {
            const Pose q = env.object_pose(g.target);
            now = std::hypot(p.pos[0] - q.pos[0], p.pos[1] - q.pos[1]) < task_->object(g.target).xy_tolerance()
                      ? over_target : lifted;
        } else if (std::hypot(grip[0] - p.pos[0], grip[1] - p.pos[1], grip[2] - p.pos[2]) < reach_radius)
            now = reached;
        stage_[i] = std::max(stage_[i], now);
    }
    for (const auto& name : others_) wrong_object_ = wrong_object_ || held_up(env, name);
}

int GoalProgress::failed_goal(const Env& env) const {
    for (size_t i = 0; i < stage_.size(); ++i)
        if (!goal_met(env, *task_, task_->goals[i])) return int(i);
    return -1;
}

std::string GoalProgress::failure(const Env& env) const {
    const int i = failed_goal(env);
    if (i < 0) return "";
    switch (stage_[size_t(i)]) {
        case none: return "reach";
        case reached: return "grasp";
        case lifted: return "carry";
        case over_target: return "place";
        case met: return "undone";
    }
    return "";
}

}  // namespace lit::sim
