// eval.h - the one episode loop (collection, in-process evaluation, evaluation through lit-server), the evaluation
// of many jobs and its resumable record; what the outcomes say is report.h.
//
//   ExpertPlanner expert(env, seed);
//   EpisodeResult r = run_episode(env, episode, expert, /*exec=*/1, on_step);
#pragma once

#include "env.h"
#include "planner.h"
#include "tasks.h"

#include "lit/policy.h"
#include "lit/threads.h"

#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace lit::sim {

struct EpisodeResult {
    bool success = false;
    int steps = 0;
    std::string failure;        // GoalProgress::failure at the end: "" on success, else reach/grasp/carry/place/undone
    int failed_goal = -1;       // the first unmet goal
    bool wrong_object = false;  // an object no goal names was lifted
};

// called with the observation the action was chosen from, before the action runs.
using StepHook = std::function<void(const Obs&, const Action&)>;

// how many actions of a chunk run before the planner is asked again: `actions`, or `holding` (when > 0) while the
// fingers are closed on something (held_fingers), i.e. while carrying and placing, where the last centimetres
// want feedback; it reads only the robot's own finger joints, as a real robot could
struct ExecRule {
    int actions = 4, holding = 0;
    ExecRule(int n_exec = 4, int n_holding = 0) : actions(n_exec), holding(n_holding) {}  // implicit: n per chunk
    int at(const Obs& obs) const { return holding > 0 && obs.gripper[0] > held_fingers ? holding : actions; }
};

EpisodeResult run_episode(Env& env, const Episode& ep, Planner& planner, const ExecRule& exec, const StepHook& on_step = {});

// one rollout's outcome, labelled for the report.
struct Outcome {
    std::string suite, task, dimension;  // dimension is "nominal" outside a perturbation manifest
    int level = 0;
    bool success = false;
    int steps = 0;
    int id = 0;           // the job's id
    uint64_t seed = 0;    // the episode's layout seed
    std::string version;  // the policy that ran it (Planner::version)
    std::string failure;  // EpisodeResult's; records written before it existed read as ""
    int failed_goal = -1;
    bool wrong_object = false;
};
nlohmann::json to_json(const Outcome& o);
Outcome outcome_from_json(const nlohmann::json& j);

// one rollout to run: the episode and how to label its outcome.
struct Job {
    Episode ep;
    std::string dimension = "nominal";
    int level = 0;
    int id = 0;  // position in the evaluation's job list: what a record and a resume refer to
};

// makes one planner per environment (each worker thread owns an Env and a planner).
using PlannerFactory = std::function<std::unique_ptr<Planner>(const Env& env)>;

// runs the jobs on `threads` workers, each with its own Env (EGL context); a progress bar on stderr.
// The first `videos` jobs of the list are recorded (agentview | wrist, 20 fps MJPG) to <video_prefix>_<id>_<task>.avi,
// with their step trace (state sensed, action executed) in <video_prefix>_<id>_<task>.csv.
// on_outcome is called for each finished episode as it finishes (serialised: one call at a time), so results can
// be written as they happen. After request_stop() workers take no new job and the episodes in progress finish;
// the outcomes returned are those that ran, in job order. A worker's exception stops the others the same way and
// is rethrown after they finish.
std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, const ExecRule& exec, int threads,
                              int image_size, bool progress, int videos = 0, const std::string& video_prefix = "",
                              const std::function<void(const Outcome&)>& on_outcome = {});
// async-signal-safe: a SIGINT handler may call it.
void request_stop();
bool stop_requested();

// PREFIX.jsonl: the settings on the first line, then one Outcome per line, appended and flushed as episodes end.
// Opening an existing file with the same settings resumes it: done() lists what it holds (a torn last line, from
// a crash mid-write, is dropped); other settings are refused with an Error naming the difference.
// warnings (a spent report seed evaluated again, seeds.h) go on the first line beside the settings, kept with
// those of earlier runs of the same record; they are not settings, so a resume does not compare them.
class EvalRecord {
public:
    EvalRecord(const std::string& path, const nlohmann::json& settings, const std::vector<std::string>& warnings = {});
    const std::vector<Outcome>& done() const { return done_; }
    const std::vector<std::string>& warnings() const { return warnings_; }
    void append(const Outcome& o);  // also checks that the policy version stays the one recorded

private:
    std::string path_;
    std::vector<Outcome> done_;
    std::vector<std::string> warnings_;
    std::string version_;
};

// how far the chunks of the policy that drives are from a reference policy's on the same observations (the
// same checkpoint at another precision, say): every observation an evaluation visits, both asked with the same
// noise seed. Shared by the planners of all workers.
class ChunkDiff {
public:
    void add(const lit::ActionChunk& driven, const lit::ActionChunk& reference);
    // {"observations", "values", "max_abs", "mean_abs", "mean_abs_reference", "max_abs_per_dim", "mean_abs_per_dim"}
    // in action units (un-normalised); per action dimension because a gripper's open/close command and an arm's
    // small deltas differ in kind
    nlohmann::json summary() const;

private:
    mutable std::mutex m_;
    long observations_ = 0, values_ = 0;
    double sum_abs_reference_ = 0;
    std::vector<double> max_per_dim_, sum_per_dim_;  // the overall max and sum are theirs
};

// asks a checkpoint in-process (lit::Policy, no DDS) for chunks.
class PolicyPlanner : public Planner {
public:
    // version: what Planner::version reports, e.g. the checkpoint's content hash; threads (optional), shared by
    // `sharers` planners calling at the same time, sets the engine's team before each call
    explicit PolicyPlanner(std::shared_ptr<const lit::Policy> policy, std::string version = "",
                           std::shared_ptr<lit::EngineThreads> threads = nullptr, int sharers = 1)
        : policy_(std::move(policy)), version_(std::move(version)), threads_(std::move(threads)), sharers_(sharers) {}
    std::string version() const override { return version_; }
    void reset(const Episode& ep) override { seed_ = ep.seed, calls_ = 0; }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override;
    // also asks `reference` for every chunk, adding the difference to `diff`; what drives stays policy's chunk
    void compare_with(std::shared_ptr<const lit::Policy> reference, std::shared_ptr<ChunkDiff> diff) {
        reference_ = std::move(reference), diff_ = std::move(diff);
    }

private:
    std::shared_ptr<const lit::Policy> policy_, reference_;
    std::shared_ptr<ChunkDiff> diff_;
    std::string version_;
    std::shared_ptr<lit::EngineThreads> threads_;
    int sharers_ = 1;
    uint64_t seed_ = 0, calls_ = 0;
};

}  // namespace lit::sim
