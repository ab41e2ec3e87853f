// eval.h - the one episode loop (collection, in-process evaluation, evaluation through lit-server) and reports.
//
//   ExpertPlanner expert(env, seed);
//   EpisodeResult r = run_episode(env, episode, expert, /*n_exec=*/1, on_step);
#pragma once

#include "env.h"
#include "tasks.h"

#include "lit/policy.h"

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace lit::sim {

// turns an observation into a chunk of actions; the loop executes the first n_exec of them, then asks again.
class Planner {
public:
    virtual ~Planner() = default;
    virtual void reset(const Episode& ep) = 0;
    virtual std::vector<Action> plan(const Obs& obs, const std::string& instruction) = 0;
};

struct EpisodeResult {
    bool success = false;
    int steps = 0;
};

// called with the observation the action was chosen from, before the action runs.
using StepHook = std::function<void(const Obs&, const Action&)>;

EpisodeResult run_episode(Env& env, const Episode& ep, Planner& planner, int n_exec, const StepHook& on_step = {});

// one rollout's outcome, labelled for the report.
struct Outcome {
    std::string suite, task, dimension;  // dimension is "nominal" outside a perturbation manifest
    int level = 0;
    bool success = false;
    int steps = 0;
};

// one rollout to run: the episode and how to label its outcome.
struct Job {
    Episode ep;
    std::string dimension = "nominal";
    int level = 0;
};

// makes one planner per environment (each worker thread owns an Env and a planner).
using PlannerFactory = std::function<std::unique_ptr<Planner>(const Env& env)>;

// runs the jobs on `threads` workers, each with its own Env (EGL context); a progress bar on stderr.
// The first `videos` jobs are recorded (agentview | wrist, 20 fps MJPG) to <video_prefix>_<job>_<task>.avi.
std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, int n_exec, int threads,
                              int image_size, bool progress, int videos = 0, const std::string& video_prefix = "");

// the engine's observation of one step: both cameras as raw RGB (borrowing obs's bytes), the 8-D state.
lit::Observation to_observation(const Obs& obs, const std::string& instruction, uint64_t seed);
// a (horizon, action_dim) row-major chunk as actions.
std::vector<Action> to_actions(const float* chunk, int horizon, int action_dim);

// asks a checkpoint in-process (lit::Policy, no DDS) for chunks.
class PolicyPlanner : public Planner {
public:
    explicit PolicyPlanner(std::shared_ptr<const lit::Policy> policy) : policy_(std::move(policy)) {}
    void reset(const Episode& ep) override { seed_ = ep.seed, calls_ = 0; }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override;

private:
    std::shared_ptr<const lit::Policy> policy_;
    uint64_t seed_ = 0, calls_ = 0;
};

// success per task, per suite and per perturbation dimension; Overall = unweighted mean of the dimensions.
nlohmann::json summarize(const std::vector<Outcome>& outcomes);
std::string to_markdown(const nlohmann::json& summary);
// a bar chart of success per suite and per dimension (PNG).
void write_success_chart(const nlohmann::json& summary, const std::string& path);

}  // namespace lit::sim
