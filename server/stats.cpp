// stats.cpp - counters and per-period percentiles for the status topic.
#include "stats.h"

#include <algorithm>
#include <cmath>

namespace lit::server {

double percentile(std::vector<double>& v, double q) {
    if (v.empty()) return 0;
    const size_t k = std::min(v.size() - 1, size_t(std::ceil(q * double(v.size()))) - (q > 0 ? 1 : 0));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
    return v[k];
}

void Stats::record_reply(msg::StatusCode status, double latency_ms) {
    std::lock_guard lock(mutex_);
    ++counts_[size_t(status)];
    if (status == msg::OK) latencies_ms_.push_back(latency_ms);
}

void Stats::record_batch(size_t size) {
    std::lock_guard lock(mutex_);
    ++period_batches_, ++batches_;
    period_requests_ += size;
}

void Stats::publish_into(msg::ServerStatus& s) {
    std::vector<double> lat;
    uint64_t batches, requests;
    {
        std::lock_guard lock(mutex_);
        lat.swap(latencies_ms_);
        batches = period_batches_, requests = period_requests_;
        period_batches_ = period_requests_ = 0;
        s.counts(std::vector<uint64_t>(counts_.begin(), counts_.end()));
    }
    s.mean_batch_size(batches ? double(requests) / double(batches) : 0.0);
    s.p50_ms(percentile(lat, 0.50));
    s.p90_ms(percentile(lat, 0.90));
    s.p99_ms(percentile(lat, 0.99));
}

std::array<uint64_t, wire::n_status_codes> Stats::counts() const {
    std::lock_guard lock(mutex_);
    return counts_;
}

uint64_t Stats::batches() const {
    std::lock_guard lock(mutex_);
    return batches_;
}

}  // namespace lit::server
