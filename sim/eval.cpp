#include "eval.h"

#include "perturb.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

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

std::vector<Outcome> evaluate(const std::vector<Job>& jobs, const PlannerFactory& make, int n_exec, int threads,
                              int image_size, bool progress, int videos, const std::string& video_prefix) {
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
                cv::VideoWriter video;
                StepHook record;
                if (int(i) < videos && image_size > 0) {
                    const std::string file = video_prefix + "_" + std::to_string(i) + "_" + j.ep.task->name + ".avi";
                    video.open(file, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 20.0,
                               cv::Size(2 * image_size, image_size));
                    if (!video.isOpened()) throw std::runtime_error("cannot write " + file);
                    record = [&video](const Obs& o, const Action&) {
                        cv::Mat agent(o.size, o.size, CV_8UC3, const_cast<uint8_t*>(o.agentview.data()));
                        cv::Mat wrist(o.size, o.size, CV_8UC3, const_cast<uint8_t*>(o.wrist.data()));
                        cv::Mat both, bgr;
                        cv::hconcat(agent, wrist, both);
                        cv::cvtColor(both, bgr, cv::COLOR_RGB2BGR);
                        video.write(bgr);
                    };
                }
                EpisodeResult r = run_episode(env, j.ep, *planner, n_exec, record);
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
