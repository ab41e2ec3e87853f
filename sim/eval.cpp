#include "eval.h"

#include "perturb.h"

#include <atomic>
#include <cstdio>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

namespace lit::sim {

using nlohmann::json;

EpisodeResult run_episode(Env& env, const Episode& ep, Planner& planner, int n_exec, const StepHook& on_step) {
    env.load(ep.scene);
    planner.reset(ep);
    std::vector<Action> queue;
    size_t next = 0;
    for (int t = 0; t < ep.task->max_steps; ++t) {
        Obs obs = env.observe();
        corrupt(ep.noise, obs.agentview, obs.size);
        if (next >= queue.size() || int(next) >= n_exec) {
            queue = planner.plan(obs, ep.instruction);
            next = 0;
        }
        const Action& a = queue.at(next++);
        if (on_step) on_step(obs, a);
        env.step(a);
        if (success(env, *ep.task)) return {true, t + 1};
    }
    return {false, ep.task->max_steps};
}

json summarize(const std::vector<Outcome>& outcomes) {
    struct Tally {
        int n = 0, ok = 0;
        void add(bool s) { ++n, ok += s; }
        json to_json() const { return {{"episodes", n}, {"successes", ok}, {"success_rate", n ? double(ok) / n : 0.0}}; }
    };
    std::map<std::string, Tally> tasks, suites, dims;
    std::map<std::string, std::map<int, Tally>> levels;
    for (const auto& o : outcomes) {
        tasks[o.task].add(o.success);
        suites[o.suite].add(o.success);
        dims[o.dimension].add(o.success);
        if (o.level > 0) levels[o.dimension][o.level].add(o.success);
    }
    json j = {{"episodes", outcomes.size()}};
    for (const auto& [k, v] : tasks) j["tasks"][k] = v.to_json();
    for (const auto& [k, v] : suites) j["suites"][k] = v.to_json();
    double sum = 0;
    int n = 0;
    for (const auto& [k, v] : dims) {
        j["dimensions"][k] = v.to_json();
        for (const auto& [l, t] : levels[k]) j["dimensions"][k]["levels"][std::to_string(l)] = t.to_json();
        if (k != "nominal") sum += v.to_json()["success_rate"].get<double>(), ++n;
    }
    if (n) j["overall"] = sum / n;  // unweighted mean over the perturbation dimensions present
    return j;
}

std::string to_markdown(const json& s) {
    std::ostringstream o;
    auto pct = [](const json& t) {
        char b[64];
        std::snprintf(b, sizeof b, "%.1f%% (%d/%d)", 100 * t["success_rate"].get<double>(), t["successes"].get<int>(),
                      t["episodes"].get<int>());
        return std::string(b);
    };
    o << "# lit-sim evaluation\n\n" << s["episodes"].get<int>() << " episodes.\n\n";
    if (s.contains("overall")) {
        char b[96];
        std::snprintf(b, sizeof b, "**Overall** (unweighted mean of the perturbation dimensions): %.1f%%\n\n",
                      100 * s["overall"].get<double>());
        o << b;
    }
    o << "| dimension | success | L1 | L2 | L3 | L4 | L5 |\n|---|---|---|---|---|---|---|\n";
    for (const auto& [k, v] : s["dimensions"].items()) {
        o << "| " << k << " | " << pct(v);
        for (int l = 1; l <= 5; ++l) {
            std::string key = std::to_string(l);
            o << " | " << (v.contains("levels") && v["levels"].contains(key) ? pct(v["levels"][key]) : "");
        }
        o << " |\n";
    }
    o << "\n| suite | success |\n|---|---|\n";
    for (const auto& [k, v] : s["suites"].items()) o << "| " << k << " | " << pct(v) << " |\n";
    o << "\n| task | success |\n|---|---|\n";
    for (const auto& [k, v] : s["tasks"].items()) o << "| " << k << " | " << pct(v) << " |\n";
    return o.str();
}

}  // namespace lit::sim

namespace lit::sim {

lit::Observation to_observation(const Obs& obs, const std::string& instruction, uint64_t seed) {
    lit::Observation o;
    o.images = {{"agentview", lit::ImageEncoding::raw_rgb8, obs.size, obs.size, obs.agentview},
                {"wrist", lit::ImageEncoding::raw_rgb8, obs.size, obs.size, obs.wrist}};
    o.instruction = instruction;
    auto s = obs.state();
    o.state.assign(s.begin(), s.end());
    o.seed = seed;
    return o;
}

std::vector<Action> to_actions(const float* chunk, int horizon, int action_dim) {
    if (action_dim != 7) throw std::runtime_error("the policy's action_dim is " + std::to_string(action_dim) + ", not 7");
    std::vector<Action> out(horizon);
    for (int h = 0; h < horizon; ++h)
        for (int i = 0; i < 7; ++i) out[h][i] = chunk[h * action_dim + i];
    return out;
}

std::vector<Action> PolicyPlanner::plan(const Obs& obs, const std::string& instruction) {
    lit::ActionChunk c = policy_->infer(to_observation(obs, instruction, seed_ * 100003 + calls_++));
    if (!c.ok()) throw std::runtime_error("policy: " + c.error);
    return to_actions(c.actions.data(), c.horizon, c.action_dim);
}

std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, int n_exec, int threads,
                              int image_size, bool progress) {
    std::vector<Outcome> out(jobs.size());
    std::atomic<size_t> next{0}, done{0}, ok{0};
    std::mutex print;
    std::exception_ptr error;
    auto worker = [&] {
        try {
            Env env(image_size);
            std::unique_ptr<Planner> planner = make(env);
            for (size_t i; (i = next++) < jobs.size();) {
                const Job& j = jobs[i];
                EpisodeResult r = run_episode(env, j.ep, *planner, n_exec);
                out[i] = {j.ep.task->suite, j.ep.task->name, j.dimension, j.level, r.success, r.steps};
                ok += r.success;
                size_t n = ++done;
                if (progress) {
                    std::lock_guard lock(print);
                    int bar = int(30 * n / jobs.size());
                    std::fprintf(stderr, "\r[%s%s] %zu/%zu episodes, %zu successes", std::string(bar, '#').c_str(),
                                 std::string(30 - bar, '.').c_str(), n, jobs.size(), size_t(ok));
                }
            }
        } catch (...) {
            std::lock_guard lock(print);
            error = std::current_exception();
            next = jobs.size();
        }
    };
    std::vector<std::thread> pool;
    for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
    if (progress) std::fprintf(stderr, "\n");
    if (error) std::rethrow_exception(error);
    return out;
}

}  // namespace lit::sim
