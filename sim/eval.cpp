#include "eval.h"

#include "perturb.h"

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <mutex>
#include <thread>

namespace lit::sim {

using nlohmann::json;

EpisodeResult run_episode(Env& env, const Episode& ep, Planner& planner, const ExecRule& exec, const StepHook& on_step) {
    env.load(ep.scene);
    planner.reset(ep);
    GoalProgress progress(env, ep);
    auto result = [&](bool ok, int steps) {
        return EpisodeResult{ok, steps, progress.failure(env), progress.failed_goal(env), progress.wrong_object()};
    };
    std::vector<Action> queue;
    size_t next = 0;
    for (int t = 0; t < ep.task->max_steps; ++t) {
        Obs obs = env.observe();
        corrupt(ep.noise, obs.agentview, obs.size);
        if (next >= queue.size() || int(next) >= exec.at(obs)) {
            queue = planner.plan(obs, ep.instruction);
            next = 0;
        }
        const Action& a = queue.at(next++);
        if (on_step) on_step(obs, a);
        env.step(a);
        progress.update(env);
        if (success(env, *ep.task)) return result(true, t + 1);
    }
    return result(false, ep.task->max_steps);
}

json to_json(const Outcome& o) {
    return {{"id", o.id},         {"suite", o.suite}, {"task", o.task},       {"dimension", o.dimension},
            {"level", o.level},   {"seed", o.seed},   {"success", o.success}, {"steps", o.steps},
            {"version", o.version}, {"failure", o.failure}, {"failed_goal", o.failed_goal},
            {"wrong_object", o.wrong_object}};
}

Outcome outcome_from_json(const json& j) {
    return {j.at("suite").get<std::string>(), j.at("task").get<std::string>(), j.at("dimension").get<std::string>(),
            j.at("level").get<int>(),         j.at("success").get<bool>(),     j.at("steps").get<int>(),
            j.at("id").get<int>(),            j.at("seed").get<uint64_t>(),    j.at("version").get<std::string>(),
            j.value("failure", std::string()), j.value("failed_goal", -1),   j.value("wrong_object", false)};
}

namespace {
json record_head(const json& settings, const std::vector<std::string>& warnings) {
    json head = {{"settings", settings}};
    if (!warnings.empty()) head["warnings"] = warnings;
    return head;
}
}  // namespace

EvalRecord::EvalRecord(const std::string& path, const json& settings, const std::vector<std::string>& warnings)
    : path_(path) {
    std::ifstream in(path);
    if (in) {
        std::string line;
        if (!std::getline(in, line)) throw std::runtime_error(path + " is empty: delete it to start over");
        json head;
        try {
            const json first = json::parse(line);
            head = first.at("settings");
            warnings_ = first.value("warnings", std::vector<std::string>());
        } catch (const std::exception&) {
            throw std::runtime_error(path + ": the first line is not an evaluation's settings");
        }
        for (const auto& [k, v] : settings.items())
            if (!head.contains(k) || head[k] != v)
                throw std::runtime_error(path + " records another evaluation (" + k + ": " +
                                         (head.contains(k) ? head[k].dump() : "missing") + ", now " + v.dump() +
                                         "); use another --out or delete it");
        std::vector<std::string> lines;
        while (std::getline(in, line)) lines.push_back(line);
        for (size_t i = 0; i < lines.size(); ++i) {
            try {
                done_.push_back(outcome_from_json(json::parse(lines[i])));
            } catch (const std::exception&) {
                if (i + 1 < lines.size()) throw std::runtime_error(path + ": line " + std::to_string(i + 2) + " is corrupt");
                break;  // a torn last line: the episode is run again
            }
        }
        in.close();
        for (const auto& o : done_)
            if (!o.version.empty()) version_ = o.version;
        for (const auto& w : warnings)
            if (std::find(warnings_.begin(), warnings_.end(), w) == warnings_.end()) warnings_.push_back(w);
        // rewrite without a torn tail, so appends start on a fresh line
        std::ofstream out(path + ".tmp");
        out << record_head(head, warnings_).dump() << "\n";
        for (const auto& o : done_) out << to_json(o).dump() << "\n";
        out.close();
        std::filesystem::rename(path + ".tmp", path);
        return;
    }
    warnings_ = warnings;
    std::ofstream out(path);
    if (!out) throw std::runtime_error("cannot write " + path);
    out << record_head(settings, warnings_).dump() << "\n";
}

void EvalRecord::append(const Outcome& o) {
    if (!version_.empty() && !o.version.empty() && o.version != version_)
        throw std::runtime_error(path_ + " was recorded with policy version " + version_ + ", but " + o.version +
                                 " answered now; use another --out or delete it");
    if (!o.version.empty()) version_ = o.version;
    std::ofstream out(path_, std::ios::app);
    out << to_json(o).dump() << "\n";
    out.flush();
    if (!out) throw std::runtime_error("cannot append to " + path_);
    done_.push_back(o);
}

std::vector<Action> PolicyPlanner::plan(const Obs& obs, const std::string& instruction) {
    if (threads_) threads_->apply(sharers_);
    const lit::Observation o = to_observation(obs, instruction, seed_ * 100003 + calls_++);
    lit::ActionChunk c = policy_->infer(o);
    if (!c.ok()) throw std::runtime_error("policy: " + c.error);
    if (reference_) {
        const lit::ActionChunk r = reference_->infer(o);
        if (!r.ok()) throw std::runtime_error("reference policy: " + r.error);
        diff_->add(c, r);
    }
    return to_actions(c.actions.data(), c.horizon, c.action_dim);
}

void ChunkDiff::add(const lit::ActionChunk& driven, const lit::ActionChunk& reference) {
    if (driven.actions.size() != reference.actions.size() || driven.action_dim != reference.action_dim)
        throw std::runtime_error("reference policy: its chunks have another shape");
    const size_t dims = std::max(1, driven.action_dim);
    std::lock_guard lock(m_);
    if (max_per_dim_.empty()) max_per_dim_.assign(dims, 0), sum_per_dim_.assign(dims, 0);
    if (max_per_dim_.size() != dims) throw std::runtime_error("reference policy: chunks of another action size");
    for (size_t i = 0; i < driven.actions.size(); ++i) {
        const double d = std::abs(double(driven.actions[i]) - reference.actions[i]);
        max_per_dim_[i % dims] = std::max(max_per_dim_[i % dims], d), sum_per_dim_[i % dims] += d;
        sum_abs_reference_ += std::abs(reference.actions[i]);
    }
    ++observations_, values_ += long(driven.actions.size());
}

json ChunkDiff::summary() const {
    std::lock_guard lock(m_);
    const double n = std::max(1L, values_);
    const double n_per_dim = sum_per_dim_.empty() ? 1 : std::max(1.0, double(values_) / double(sum_per_dim_.size()));
    std::vector<double> mean_per_dim;
    for (double s : sum_per_dim_) mean_per_dim.push_back(s / n_per_dim);
    double max_abs = 0, sum_abs = 0;
    for (size_t d = 0; d < sum_per_dim_.size(); ++d) max_abs = std::max(max_abs, max_per_dim_[d]), sum_abs += sum_per_dim_[d];
    return {{"observations", observations_}, {"values", values_}, {"max_abs", max_abs}, {"mean_abs", sum_abs / n},
            {"mean_abs_reference", sum_abs_reference_ / n}, {"max_abs_per_dim", max_per_dim_},
            {"mean_abs_per_dim", mean_per_dim}};
}

namespace {
std::atomic<bool> stop_flag{false};
}  // namespace

void request_stop() { stop_flag = true; }
bool stop_requested() { return stop_flag; }

std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, const ExecRule& exec, int threads,
                              int image_size, bool progress, int videos, const std::string& video_prefix,
                              const std::function<void(const Outcome&)>& on_outcome) {
    std::vector<std::optional<Outcome>> out(jobs.size());
    std::atomic<size_t> next{0}, done{0}, ok{0};
    std::atomic<bool> failed{false};
    std::mutex print;
    std::exception_ptr error;
    auto worker = [&] {
        try {
            Env env(image_size);
            std::unique_ptr<Planner> planner = make(env);
            for (size_t i; !stop_flag && !failed && (i = next++) < jobs.size();) {
                const Job& j = jobs[i];
                cv::VideoWriter video;
                std::ofstream trace;
                StepHook record;
                if (int(i) < videos && image_size > 0) {
                    const std::string stem = video_prefix + "_" + std::to_string(j.id) + "_" + j.ep.task->name;
                    video.open(stem + ".avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 20.0,
                               cv::Size(2 * image_size, image_size));
                    if (!video.isOpened()) throw std::runtime_error("cannot write " + stem + ".avi");
                    trace.open(stem + ".csv");
                    if (!trace) throw std::runtime_error("cannot write " + stem + ".csv");
                    // then every object's position: where a stacking episode carried its cube, against its target
                    trace << "step,x,y,z,rx,ry,rz,finger_l,finger_r,a_x,a_y,a_z,a_rx,a_ry,a_rz,a_grip";
                    for (const auto& obj : j.ep.scene.objects)
                        trace << ',' << obj.name << "_x," << obj.name << "_y," << obj.name << "_z";
                    trace << '\n';
                    record = [&video, &trace, &env, &objects = j.ep.scene.objects, step = 0](const Obs& o,
                                                                                           const Action& a) mutable {
                        cv::Mat agent(o.size, o.size, CV_8UC3, const_cast<uint8_t*>(o.agentview.data()));
                        cv::Mat wrist(o.size, o.size, CV_8UC3, const_cast<uint8_t*>(o.wrist.data()));
                        cv::Mat both, bgr;
                        cv::hconcat(agent, wrist, both);
                        cv::cvtColor(both, bgr, cv::COLOR_RGB2BGR);
                        video.write(bgr);
                        // what the robot sensed and what it was told, step by step: where a stall shows
                        trace << step++;
                        for (float v : o.state()) trace << ',' << v;
                        for (float v : a) trace << ',' << v;
                        for (const auto& obj : objects)
                            for (double v : env.object_pose(obj.name).pos) trace << ',' << v;
                        trace << '\n';
                    };
                }
                EpisodeResult r = run_episode(env, j.ep, *planner, exec, record);
                const Outcome o{j.ep.task->suite, j.ep.task->name, j.dimension, j.level, r.success, r.steps,
                                j.id, j.ep.seed, planner->version(), r.failure, r.failed_goal, r.wrong_object};
                std::lock_guard lock(print);
                if (on_outcome) on_outcome(o);  // may throw (a record that cannot be written): stops everyone
                out[i] = o;
                ok += r.success;
                size_t n = ++done;
                if (progress) {
                    int bar = int(30 * n / jobs.size());
                    std::fprintf(stderr, "\r[%s%s] %zu/%zu episodes, %zu successes", std::string(bar, '#').c_str(),
                                 std::string(30 - bar, '.').c_str(), n, jobs.size(), size_t(ok));
                }
            }
        } catch (...) {
            std::lock_guard lock(print);
            if (!error) error = std::current_exception();
            failed = true;
        }
    };
    std::vector<std::thread> pool;
    for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
    if (progress) std::fprintf(stderr, "\n");
    if (error) std::rethrow_exception(error);
    std::vector<Outcome> ran;
    for (auto& o : out)
        if (o) ran.push_back(std::move(*o));
    return ran;
}

}  // namespace lit::sim
