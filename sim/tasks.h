// tasks.h - the four suites (spatial, object, goal, long), their instructions, layouts and success predicates.
//
//   const Task& t = find_task("goal_red_cube_plate");
//   Episode ep = make_episode(t, seed);         // layout drawn within the task's training ranges
//   env.load(ep.scene); ... success(env, t);    // every goal met, objects at rest and released
#pragma once

#include "env.h"
#include "scene.h"

#include <cstdint>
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

}  // namespace lit::sim
