// report.cpp - what an evaluation's outcomes say: success with intervals per task, suite and dimension, the
// failures by stage, as JSON, Markdown and a bar chart (report.h).
#include "report.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

namespace lit::sim {

using nlohmann::json;

std::pair<double, double> wilson95(int k, int n) {
    if (n <= 0) return {0.0, 1.0};
    const double z = 1.959963984540054, p = double(k) / n, z2n = z * z / n;
    const double centre = (p + z2n / 2) / (1 + z2n), half = z * std::sqrt(p * (1 - p) / n + z2n / (4.0 * n)) / (1 + z2n);
    return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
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

}  // namespace lit::sim
