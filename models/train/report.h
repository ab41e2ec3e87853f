// report.h - what a person watching a training run sees: a progress bar, a JSONL log and a loss-curve PNG.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace lit::train {

// one line of the training log (train_log.jsonl).
struct LogRow {
    std::string stage;
    int64_t step = 0;          // global optimisation step, over all stages (1-based)
    int64_t stage_step = 0;    // step inside its stage (1-based)
    double loss = 0, action_loss = 0, pose_loss = -1;  // pose_loss < 0: no pose decoder
    double lr = 0, steps_per_s = 0, samples_per_s = 0;
};

// the loss accounting of a stage: the mean losses of the steps since the last log row, and their rate.
class LossWindow {
public:
    LossWindow() : start_(std::chrono::steady_clock::now()) {}
    // one applied update's losses; pose < 0: the stage has no pose loss
    void add(double loss, double action, double pose);
    int steps() const { return steps_; }
    // the window as a log row (its means, lr and rates since it opened); a new window opens
    LogRow close(const std::string& stage, int64_t step, int64_t stage_step, double lr, int batch_size);

private:
    double loss_ = 0, action_ = 0, pose_ = 0;
    bool has_pose_ = false;
    int steps_ = 0;
    std::chrono::steady_clock::time_point start_;
};

void append_log(const std::string& path, const LogRow& row);
// the rows of a log, keeping only steps <= up_to (a resumed run rewrites what came after its checkpoint).
std::vector<LogRow> read_log(const std::string& path, int64_t up_to);
void write_log(const std::string& path, const std::vector<LogRow>& rows);

// action and pose loss against the global step (log scale), one colour per stage, as a PNG.
void plot_losses(const std::vector<LogRow>& rows, const std::string& path, const std::string& title);

// a one-line progress bar on stderr: steps, steps/s, ETA and the latest metrics; redrawn at most 5 times a second.
class Progress {
public:
    Progress(std::string label, int64_t total, int64_t done);
    void update(int64_t done, const std::string& metrics);
    void finish();

private:
    std::string label_;
    int64_t total_, start_, done_ = 0;
    std::chrono::steady_clock::time_point t0_, last_;
    bool tty_;
};

std::string format_duration(double seconds);

}  // namespace lit::train
