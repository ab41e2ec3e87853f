// tasks.h - the four suites (spatial, object, goal, long), their instructions, layouts and success predicates.
//
//   const Task& t = find_task("goal_red_cube_plate");
//   Episode ep = make_episode(t, seed);         // layout drawn within the task's training ranges
//   env.load(ep.scene); ... success(env, t);    // every goal met, objects at rest and released
#pragma once

#include "env.h"
#include "scene.h"

#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

namespace lit::sim {

// deterministic across platforms: mt19937_64 is fully specified, the distributions here are our own.
struct Rng {
    std::mt19937_64 g;
    explicit Rng(uint64_t seed) : g(seed) {}
    double uniform(double lo = 0, double hi = 1) { return lo + (hi - lo) * double(g() >> 11) * 0x1.0p-53; }
    int below(int n) { return int(uniform() * n) % n; }
    double normal();
};

// one pick-and-place step: move `object` on (or into, for a bowl) `target`.
struct Goal {
    std::string object, target;
};

struct Task {
    std::string suite, name, instruction;
    std::vector<Object> objects;             // x, y are the centres of the placement regions
    std::vector<std::array<double, 2>> spread;  // half-extent of each object's placement region
    std::vector<Goal> goals;                 // in order; the long suite has two
    int max_steps = 300;
    const Object& object(const std::string& name) const;
};

const std::vector<Task>& all_tasks();
const std::vector<std::string>& suite_names();
std::vector<const Task*> suite_tasks(const std::string& suite);  // "all" gives every task
const Task& find_task(const std::string& name);

// a sensor-noise corruption of the agentview image (perturb.h applies it).
struct SensorNoise {
    std::string kind;  // empty: none
    int level = 0;
    uint64_t seed = 0;
};

// everything one rollout needs; perturbations edit it before the rollout.
struct Episode {
    const Task* task = nullptr;
    uint64_t seed = 0;
    Scene scene;
    std::string instruction;
    SensorNoise noise;
};

// objects placed within their regions scaled by `jitter` (1 = training ranges), start pose varied.
Scene sample_scene(const Task& t, uint64_t seed, double jitter = 1.0);
Episode make_episode(const Task& t, uint64_t seed);

// places `obj` without overlapping anything in `placed`; false when no spot was found.
bool place_free(Object& obj, const std::vector<Object>& placed, double cx, double cy, double dx, double dy, Rng& rng);

bool goal_met(const Env& env, const Task& t, const Goal& g);
bool success(const Env& env, const Task& t);

// how far a rollout got, for the failure report: updated after every control step, it keeps for each goal the
// furthest stage reached so far. A failure is named by the first unmet goal and the first stage it never passed:
//   reach  the grip point never came within reach_radius of the object
//   grasp  it came near, but the object was never lifted in the gripper
//   carry  lifted, but never held above the target (within the target's tolerance)
//   place  held above the target, but never set down at rest and released there
//   undone the goal was met once and undone later (long suite: the first object knocked off)
// and wrong_object says whether an object no goal names was lifted at some point.
class GoalProgress {
public:
    static constexpr double reach_radius = 0.04, lift_height = 0.02;  // m
    GoalProgress(const Env& env, const Episode& ep);  // call after env.load(ep.scene)
    void update(const Env& env);
    // "" while every goal is met now, else "<stage>" naming what the first unmet goal never did
    std::string failure(const Env& env) const;
    int failed_goal(const Env& env) const;  // index of the first unmet goal; -1 when all are met
    bool wrong_object() const { return wrong_object_; }

private:
    enum Stage { none, reached, lifted, over_target, met };
    const Task* task_;
    std::vector<Stage> stage_;          // per goal
    std::vector<std::string> others_;   // objects no goal moves (targets count as others: lifting a plate is wrong)
    std::map<std::string, double> rest_z_;  // each object's centre height after settling
    bool wrong_object_ = false;
    bool held_up(const Env& env, const std::string& name) const;  // above its rest height, in the gripper
};

}  // namespace lit::sim
