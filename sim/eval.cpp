#include "eval.h"

#include "perturb.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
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
    GoalProgress progress(env, ep);
    auto result = [&](bool ok, int steps) {
        return EpisodeResult{ok, steps, progress.failure(env), progress.failed_goal(env), progress.wrong_object()};
    };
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
        progress.update(env);
        if (success(env, *ep.task)) return result(true, t + 1);
    }
    return result(false, ep.task->max_steps);
}

std::pair<double, double> wilson95(int k, int n) {
    if (n <= 0) return {0.0, 1.0};
    const double z = 1.959963984540054, p = double(k) / n, z2n = z * z / n;
    const double centre = (p + z2n / 2) / (1 + z2n), half = z * std::sqrt(p * (1 - p) / n + z2n / (4.0 * n)) / (1 + z2n);
    return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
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

EvalRecord::EvalRecord(const std::string& path, const json& settings) : path_(path) {
    std::ifstream in(path);
    if (in) {
        std::string line;
        if (!std::getline(in, line)) throw std::runtime_error(path + " is empty: delete it to start over");
        json head;
        try {
            head = json::parse(line).at("settings");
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
        // rewrite without a torn tail, so appends start on a fresh line
        std::ofstream out(path + ".tmp");
        out << json{{"settings", head}}.dump() << "\n";
        for (const auto& o : done_) out << to_json(o).dump() << "\n";
        out.close();
        std::filesystem::rename(path + ".tmp", path);
        return;
    }
    std::ofstream out(path);
    if (!out) throw std::runtime_error("cannot write " + path);
    out << json{{"settings", settings}}.dump() << "\n";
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

json summarize(const std::vector<Outcome>& outcomes) {
    struct Tally {
        int n = 0, ok = 0;
        void add(bool s) { ++n, ok += s; }
        json to_json() const {
            const auto [lo, hi] = wilson95(ok, n);
            return {{"episodes", n}, {"successes", ok}, {"success_rate", n ? double(ok) / n : 0.0}, {"ci95", {lo, hi}}};
        }
    };
    std::map<std::string, Tally> tasks, suites, dims;
    std::map<std::string, std::map<int, Tally>> levels;
    std::map<std::string, std::map<std::string, int>> failures;  // suite -> stage -> count
    for (const auto& o : outcomes) {
        if (!o.success) {
            ++failures[o.suite][o.failure.empty() ? "unrecorded" : o.failure];
            if (o.wrong_object) ++failures[o.suite]["wrong_object"];
        }
        tasks[o.task].add(o.success);
        suites[o.suite].add(o.success);
        dims[o.dimension].add(o.success);
        if (o.level > 0) levels[o.dimension][o.level].add(o.success);
    }
    json j = {{"episodes", outcomes.size()}};
    for (const auto& [k, v] : tasks) j["tasks"][k] = v.to_json();
    for (const auto& [k, v] : suites) j["suites"][k] = v.to_json();
    for (const auto& [k, v] : failures) j["failures"][k] = v;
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
        char b[96];
        const auto [lo, hi] = wilson95(t["successes"].get<int>(), t["episodes"].get<int>());
        std::snprintf(b, sizeof b, "%.1f%% (%d/%d) [%.0f, %.0f]", 100 * t["success_rate"].get<double>(),
                      t["successes"].get<int>(), t["episodes"].get<int>(), 100 * lo, 100 * hi);
        return std::string(b);
    };
    o << "# lit-sim evaluation\n\n" << s["episodes"].get<int>()
      << " episodes; success rates with their 95% Wilson intervals in brackets.\n\n";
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
    if (s.contains("failures")) {
        // where the failed episodes stopped: the first stage their first unmet goal never passed (eval.h)
        const char* stages[] = {"reach", "grasp", "carry", "place", "undone", "unrecorded"};
        o << "\nFailures by the stage the first unmet goal never passed (reach: never near the object; grasp: never "
             "lifted it; carry: never over the target; place: never set down there; undone: met, then undone), and "
             "failures in which an object no goal names was lifted:\n\n| suite | failures |";
        for (const char* st : stages) o << " " << st << " |";
        o << " wrong object |\n|---|---|---|---|---|---|---|---|---|\n";
        for (const auto& [suite, counts] : s["failures"].items()) {
            int n = s["suites"][suite]["episodes"].get<int>() - s["suites"][suite]["successes"].get<int>();
            o << "| " << suite << " | " << n << " |";
            for (const char* st : stages) o << " " << counts.value(st, 0) << " |";
            o << " " << counts.value("wrong_object", 0) << " |\n";
        }
    }
    return o.str();
}

}  // namespace lit::sim

namespace lit::sim {

std::vector<Action> PolicyPlanner::plan(const Obs& obs, const std::string& instruction) {
    if (threads_) threads_->apply(sharers_);
    lit::ActionChunk c = policy_->infer(to_observation(obs, instruction, seed_ * 100003 + calls_++));
    if (!c.ok()) throw std::runtime_error("policy: " + c.error);
    return to_actions(c.actions.data(), c.horizon, c.action_dim);
}

void write_success_chart(const json& summary, const std::string& path) {
    std::vector<std::pair<std::string, double>> bars;
    for (const char* group : {"suites", "dimensions"})
        if (summary.contains(group))
            for (const auto& [name, t] : summary[group].items()) bars.emplace_back(name, t["success_rate"].get<double>());
    const int bar_w = 70, gap = 20, h = 360, top = 40, bottom = 110, w = std::max(400, int(bars.size()) * (bar_w + gap) + gap);
    cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
    const int base = h - bottom, span = base - top;
    cv::putText(img, "success rate", {gap, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.6, {0, 0, 0}, 1, cv::LINE_AA);
    for (int pct = 0; pct <= 100; pct += 25) {
        const int y = base - span * pct / 100;
        cv::line(img, {gap / 2, y}, {w - gap / 2, y}, {220, 220, 220}, 1);
        cv::putText(img, std::to_string(pct) + "%", {w - 45, y - 3}, cv::FONT_HERSHEY_SIMPLEX, 0.4, {120, 120, 120}, 1,
                    cv::LINE_AA);
    }
    for (size_t i = 0; i < bars.size(); ++i) {
        const int x = gap + int(i) * (bar_w + gap), y = base - int(span * bars[i].second);
        cv::rectangle(img, {x, y}, {x + bar_w, base}, {180, 120, 40}, cv::FILLED);
        char label[32];
        std::snprintf(label, sizeof label, "%.0f%%", 100 * bars[i].second);
        cv::putText(img, label, {x + 12, y - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
        // names under the bars, turned 90 degrees so long dimension names fit
        cv::Mat text(bar_w, bottom - 10, CV_8UC3, cv::Scalar(255, 255, 255));
        cv::putText(text, bars[i].first.substr(0, 14), {4, bar_w / 2 + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1,
                    cv::LINE_AA);
        cv::Mat turned;
        cv::rotate(text, turned, cv::ROTATE_90_CLOCKWISE);
        turned.copyTo(img(cv::Rect(x, base + 5, turned.cols, turned.rows)));
    }
    cv::imwrite(path, img);
}

namespace {
std::atomic<bool> stop_flag{false};
}  // namespace

void request_stop() { stop_flag = true; }
bool stop_requested() { return stop_flag; }

std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, int n_exec, int threads,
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
                    trace << "step,x,y,z,rx,ry,rz,finger_l,finger_r,a_x,a_y,a_z,a_rx,a_ry,a_rz,a_grip\n";
                    record = [&video, &trace, step = 0](const Obs& o, const Action& a) mutable {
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
                        trace << '\n';
                    };
                }
                EpisodeResult r = run_episode(env, j.ep, *planner, n_exec, record);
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
