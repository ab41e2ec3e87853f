// intervene.cpp - counterfactual interventions and their grip-point paths (intervene.h).
#include "intervene.h"

#include "perturb.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <set>

namespace lit::sim {

namespace {

std::set<std::string> object_names(const Task& t) {
    std::set<std::string> names;
    for (const auto& o : t.objects) names.insert(o.name);
    return names;
}

}  // namespace

std::vector<Intervention> interventions(const Task& task, uint64_t seed) {
    const Episode clean = make_episode(task, seed);
    std::vector<Intervention> out = {{"clean", clean}, {"distractor", clean}, {"blur", clean}};
    // the perturbations' own rules, with fixed parameters (seeds derived from the episode's)
    perturbation("layout").apply({{"kind", "distractors"}, {"distractors", 1}, {"jitter", 1.0}, {"seed", seed + 1}}, out[1].ep);
    perturbation("sensor_noise").apply({{"kind", "gaussian"}, {"level", 3}, {"seed", seed + 2}}, out[2].ep);
    for (const Task& other : all_tasks())
        if (&other != &task && object_names(other) == object_names(task)) {
            Intervention goal{"goal", clean};
            goal.ep.task = &other, goal.ep.instruction = other.instruction;
            out.push_back(goal);
            break;
        }
    return out;
}

std::vector<Trajectory> intervene(Env& env, const Task& task, uint64_t seed, Planner& planner, int n_exec) {
    std::vector<Trajectory> runs;
    for (const Intervention& i : interventions(task, seed)) {
        Trajectory t{i.name, i.ep.instruction, {}, {}};
        t.result = run_episode(env, i.ep, planner, n_exec, [&](const Obs& obs, const Action&) { t.grip.push_back(obs.ee_pos); });
        runs.push_back(std::move(t));
    }
    return runs;
}

double trajectory_distance(const Trajectory& a, const Trajectory& b) {
    const size_t n = std::max(a.grip.size(), b.grip.size());
    if (a.grip.empty() || b.grip.empty()) return 0.0;
    double sum = 0;
    for (size_t k = 0; k < n; ++k) {
        const auto& p = a.grip[std::min(k, a.grip.size() - 1)];
        const auto& q = b.grip[std::min(k, b.grip.size() - 1)];
        sum += std::sqrt(double(p[0] - q[0]) * (p[0] - q[0]) + double(p[1] - q[1]) * (p[1] - q[1]) +
                         double(p[2] - q[2]) * (p[2] - q[2]));
    }
    return sum / double(n);
}

void plot_trajectories(const std::vector<Trajectory>& runs, const std::string& png) {
    // two 360x360 panels: top view (x right, y up) and side view (x right, z up), one shared x range
    const int side = 360, margin = 30;
    float lo[3] = {1e9f, 1e9f, 1e9f}, hi[3] = {-1e9f, -1e9f, -1e9f};
    for (const auto& r : runs)
        for (const auto& p : r.grip)
            for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    float span = 0.05f;
    for (int a = 0; a < 3; ++a) span = std::max(span, hi[a] - lo[a]);
    cv::Mat img(side + 2 * margin + 20 * int(runs.size()), 2 * (side + 2 * margin), CV_8UC3, cv::Scalar(255, 255, 255));
    const cv::Scalar colours[] = {{0, 0, 0}, {40, 40, 220}, {220, 120, 20}, {40, 160, 40}, {160, 40, 160}};
    auto to_px = [&](int panel, float u, float v, int au, int av) {
        const float cu = (lo[au] + hi[au]) / 2, cv_ = (lo[av] + hi[av]) / 2;
        return cv::Point(panel * (side + 2 * margin) + margin + int((u - cu) / span * side * 0.9f + side / 2),
                         margin + int(side / 2 - (v - cv_) / span * side * 0.9f));
    };
    const char* titles[] = {"top view (x, y)", "side view (x, z)"};
    for (int panel = 0; panel < 2; ++panel) {
        const int av = panel == 0 ? 1 : 2;
        cv::rectangle(img, {panel * (side + 2 * margin) + margin, margin}, {panel * (side + 2 * margin) + margin + side, margin + side},
                      {200, 200, 200});
        cv::putText(img, titles[panel], {panel * (side + 2 * margin) + margin, margin - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0});
        for (size_t r = 0; r < runs.size(); ++r) {
            std::vector<cv::Point> pts;
            for (const auto& p : runs[r].grip) pts.push_back(to_px(panel, p[0], p[av], 0, av));
            cv::polylines(img, pts, false, colours[r % 5], 2, cv::LINE_AA);
            if (!pts.empty()) cv::circle(img, pts.front(), 4, colours[r % 5], cv::FILLED);
        }
    }
    for (size_t r = 0; r < runs.size(); ++r) {
        const std::string label = runs[r].name + (runs[r].result.success ? " (success)" : " (failure)") +
                                  (r > 0 ? ", " + std::to_string(int(std::lround(1000 * trajectory_distance(runs[r], runs[0])))) +
                                               " mm from clean" : "") + ": " + runs[r].instruction;
        cv::putText(img, label, {margin, side + 2 * margin + 20 * int(r)}, cv::FONT_HERSHEY_SIMPLEX, 0.45, colours[r % 5], 1, cv::LINE_AA);
    }
    if (!cv::imwrite(png, img)) throw std::runtime_error("cannot write " + png);
}

}  // namespace lit::sim
