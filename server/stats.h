// stats.h - what the status topic reports: counts by status since start, and per period the latency
// percentiles and the mean batch size (Triton's inference count / execution count).
#pragma once

#include "lit/wire.h"

#include <array>
#include <mutex>
#include <vector>

namespace lit::server {

class Stats {
public:
    void record_reply(msg::StatusCode status, double latency_ms);
    void record_batch(size_t size);
    // fills counts, percentiles and mean batch size, and starts a new period.
    void publish_into(msg::ServerStatus& s);
    std::array<uint64_t, wire::n_status_codes> counts() const;
    uint64_t batches() const;

private:
    mutable std::mutex mutex_;
    std::array<uint64_t, wire::n_status_codes> counts_{};
    std::vector<double> latencies_ms_;  // this period, successful replies only
    uint64_t period_batches_ = 0, period_requests_ = 0, batches_ = 0;
};

// the q-quantile (0..1) of v by nearest rank; v is reordered. 0 when empty.
double percentile(std::vector<double>& v, double q);

}  // namespace lit::server
