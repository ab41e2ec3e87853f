// report.cpp - progress bar, JSONL log and OpenCV loss plot.
#include "report.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

namespace lit::train {

using nlohmann::json;

namespace {
json row_json(const LogRow& r) {
    json j{{"stage", r.stage}, {"step", r.step}, {"stage_step", r.stage_step}, {"loss", r.loss},
           {"action_loss", r.action_loss}, {"lr", r.lr}, {"steps_per_s", r.steps_per_s},
           {"samples_per_s", r.samples_per_s}};
    if (r.pose_loss >= 0) j["pose_loss"] = r.pose_loss;
    return j;
}
}  // namespace

void LossWindow::add(double loss, double action, double pose) {
    loss_ += loss, action_ += action, pose_ += pose, ++steps_;
    has_pose_ = pose >= 0;
}

LogRow LossWindow::close(const std::string& stage, int64_t step, int64_t stage_step, double lr, int batch_size) {
    const auto now = std::chrono::steady_clock::now();
    const double secs = std::chrono::duration<double>(now - start_).count(), n = steps_;
    const LogRow row{stage, step, stage_step, loss_ / n, action_ / n, has_pose_ ? pose_ / n : -1, lr, n / secs,
                     n * batch_size / secs};
    *this = LossWindow();
    return row;
}

void append_log(const std::string& path, const LogRow& r) {
    std::ofstream(path, std::ios::app) << row_json(r).dump() << "\n";
}

void write_log(const std::string& path, const std::vector<LogRow>& rows) {
    std::ofstream out(path, std::ios::trunc);
    for (const auto& r : rows) out << row_json(r).dump() << "\n";
}

std::vector<LogRow> read_log(const std::string& path, int64_t up_to) {
    std::vector<LogRow> rows;
    std::ifstream in(path);
    for (std::string line; std::getline(in, line);) {
        if (line.empty()) continue;
        const json j = json::parse(line, nullptr, false);
        if (j.is_discarded()) continue;  // a line cut by an interruption
        LogRow r;
        r.stage = j.value("stage", ""), r.step = j.value("step", int64_t(0)), r.stage_step = j.value("stage_step", int64_t(0));
        r.loss = j.value("loss", 0.0), r.action_loss = j.value("action_loss", 0.0), r.pose_loss = j.value("pose_loss", -1.0);
        r.lr = j.value("lr", 0.0), r.steps_per_s = j.value("steps_per_s", 0.0), r.samples_per_s = j.value("samples_per_s", 0.0);
        if (r.step <= up_to) rows.push_back(r);
    }
    return rows;
}

void plot_losses(const std::vector<LogRow>& rows, const std::string& path, const std::string& title) {
    const int W = 900, Hh = 520, left = 70, right = 20, top = 40, bottom = 50;
    cv::Mat img(Hh, W, CV_8UC3, cv::Scalar(255, 255, 255));
    if (rows.empty()) {
        cv::imwrite(path, img);
        return;
    }
    double lo = 1e30, hi = -1e30;
    int64_t max_step = 1;
    for (const auto& r : rows) {
        for (double v : {r.action_loss, r.pose_loss})
            if (v > 0) lo = std::min(lo, v), hi = std::max(hi, v);
        max_step = std::max(max_step, r.step);
    }
    if (!(hi > lo)) hi = lo * 10 + 1e-9;
    const double llo = std::floor(std::log10(lo)), lhi = std::ceil(std::log10(hi));
    auto px = [&](double step, double v) {
        const double x = left + (W - left - right) * step / double(max_step);
        const double y = top + (Hh - top - bottom) * (lhi - std::log10(v)) / std::max(lhi - llo, 1.0);
        return cv::Point(int(x), int(y));
    };
    const cv::Scalar grey(200, 200, 200), black(0, 0, 0), boundary(150, 150, 150);
    for (double e = llo; e <= lhi; e += 1) {
        cv::line(img, px(0, std::pow(10, e)), px(double(max_step), std::pow(10, e)), grey);
        cv::putText(img, "1e" + std::to_string(int(e)), px(0, std::pow(10, e)) + cv::Point(-55, 5),
                    cv::FONT_HERSHEY_SIMPLEX, 0.45, black);
    }
    cv::rectangle(img, cv::Point(left, top), cv::Point(W - right, Hh - bottom), black);
    cv::putText(img, title, cv::Point(left, 25), cv::FONT_HERSHEY_SIMPLEX, 0.6, black);
    // x ticks every 1, 2 or 5 x 10^k steps, at most 10 of them
    const double raw = double(max_step) / 10, mag = std::pow(10, std::floor(std::log10(std::max(raw, 1.0))));
    const int64_t tick = int64_t(raw <= mag ? mag : raw <= 2 * mag ? 2 * mag : raw <= 5 * mag ? 5 * mag : 10 * mag);
    for (int64_t t = 0; t <= max_step; t += std::max<int64_t>(tick, 1)) {
        const int x = px(double(t), std::pow(10, llo)).x;
        cv::line(img, cv::Point(x, Hh - bottom), cv::Point(x, Hh - bottom + 5), black);
        const std::string label = std::to_string(t);
        cv::putText(img, label, cv::Point(x - 4 * int(label.size()), Hh - bottom + 20), cv::FONT_HERSHEY_SIMPLEX, 0.4,
                    black);
    }
    cv::putText(img, "step", cv::Point(W - right - 40, Hh - 8), cv::FONT_HERSHEY_SIMPLEX, 0.45, black);
    // one pair of colours per stage: action loss solid and dark, pose loss lighter
    const cv::Scalar action_colours[] = {{180, 90, 0}, {0, 100, 220}, {60, 150, 0}};
    const cv::Scalar pose_colours[] = {{230, 180, 120}, {120, 190, 255}, {140, 220, 120}};
    std::map<std::string, int> stage_ids;
    for (const auto& r : rows) stage_ids.emplace(r.stage, int(stage_ids.size()));
    int legend = 0;
    for (const auto& [stage, id] : stage_ids) {
        std::vector<cv::Point> act, pose;
        int64_t first = -1;  // the global step the stage began after: its first row's step less its stage step
        for (const auto& r : rows) {
            if (r.stage != stage) continue;
            if (first < 0) first = r.step - r.stage_step;
            if (r.action_loss > 0) act.push_back(px(double(r.step), r.action_loss));
            if (r.pose_loss > 0) pose.push_back(px(double(r.step), r.pose_loss));
        }
        if (id > 0) cv::line(img, px(double(first), std::pow(10, lhi)), px(double(first), std::pow(10, llo)), boundary, 2);
        const cv::Scalar ca = action_colours[id % 3], cp = pose_colours[id % 3];
        cv::polylines(img, act, false, ca, 2, cv::LINE_AA);
        cv::polylines(img, pose, false, cp, 2, cv::LINE_AA);
        auto entry = [&](const std::string& text, const cv::Scalar& c) {
            const cv::Point at(W - right - 230, top + 20 + 20 * legend++);
            cv::line(img, at, at + cv::Point(25, 0), c, 3);
            cv::putText(img, text, at + cv::Point(32, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, black);
        };
        entry(stage + " action loss", ca);
        if (!pose.empty()) entry(stage + " pose loss", cp);
    }
    cv::imwrite(path, img);
}

std::string format_duration(double s) {
    if (!std::isfinite(s) || s < 0) return "--:--";
    const long t = long(s + 0.5);
    char buf[32];
    if (t >= 3600) std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
    else std::snprintf(buf, sizeof buf, "%02ld:%02ld", t / 60, t % 60);
    return buf;
}

Progress::Progress(std::string label, int64_t total, int64_t done)
    : label_(std::move(label)), total_(total), start_(done), done_(done), t0_(std::chrono::steady_clock::now()),
      last_(t0_ - std::chrono::seconds(1)), tty_(isatty(STDERR_FILENO)) {}

void Progress::update(int64_t done, const std::string& metrics) {
    done_ = done;
    const auto now = std::chrono::steady_clock::now();
    // redraw at most 5 times a second on a terminal, every 10 s in a log file
    if (now - last_ < (tty_ ? std::chrono::milliseconds(200) : std::chrono::milliseconds(10000)) && done < total_) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - t0_).count();
    const double rate = elapsed > 0 ? double(done - start_) / elapsed : 0;
    const int width = 24, filled = int(width * double(done) / double(std::max<int64_t>(total_, 1)));
    std::string bar(size_t(filled), '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "%s%s [%s] %lld/%lld  %.2f it/s  ETA %s  %s%s", tty_ ? "\r" : "", label_.c_str(), bar.c_str(),
                 (long long)done, (long long)total_, rate,
                 format_duration(rate > 0 ? double(total_ - done) / rate : -1).c_str(), metrics.c_str(),
                 tty_ ? "\033[K" : "\n");
    std::fflush(stderr);
}

void Progress::finish() {
    if (tty_) std::fprintf(stderr, "\n");
}

}  // namespace lit::train
