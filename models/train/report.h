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
