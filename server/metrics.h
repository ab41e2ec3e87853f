// metrics.h - what lit-server tells Prometheus, in Triton's vocabulary where it fits, kept by prometheus-cpp.
//
//   lit_requests_total{model, version, status}       replies written, by the model that answered or was asked
//                                                     for ("unknown" when the name is none served: a client's
//                                                     names never become label sets), the version that answered
//                                                     ("" when none did) and the status; openpi frames refused
//                                                     before decoding count as INVALID_ARGUMENT
//   lit_request_duration_seconds{model}              arrival -> reply written, every reply
//   lit_queue_duration_seconds{model}                waiting to be prepared and for its batch, computed requests
//   lit_preprocess_duration_seconds{model}           decoding, resizing, tokenising of one request
//   lit_inference_duration_seconds{model}            the forward pass of the request's batch
//   lit_batch_size{model}                            requests per engine pass (a histogram)
//   lit_non_finite_chunks_total{model}               chunks with a NaN or infinite value, answered INTERNAL, not OK
//   lit_queue_depth, lit_in_flight                   requests waiting (to be prepared or for a batch), and being
//                                                     computed, at the scrape
//   lit_model_loads_total{model}, lit_model_swaps_total{model}, lit_model_load_failures_total{model}
//   lit_model_version_info{model, version} 1         the version serving now, one series per model
//   lit_dds_matched_requesters                       client reply readers matched by the reply writer
//   process_resident_memory_bytes, process_cpu_seconds_total    read from /proc/self at the scrape
//
// Every method is thread-safe; counters only grow, so a scrape never resets what another scrape sees.
#pragma once

#include "lit/wire.h"

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace lit::server {

class Metrics {
public:
    Metrics();
    void reply(const std::string& model, const std::string& version, msg::StatusCode status, double seconds);
    // one computed request of a batch of `batch_size`
    void computed(const std::string& model, double queue_s, double preprocess_s, double inference_s);
    void batch(const std::string& model, size_t size);
    // a computed chunk with a NaN or infinite value, answered INTERNAL instead of OK
    void non_finite(const std::string& model);
    // a checkpoint loaded as `model` (a swap when the model already served another version), or refused
    void loaded(const std::string& model, const std::string& version, bool swap);
    void load_failed(const std::string& model);
    // a resent request: dropped while its first copy is in flight, or answered from the first copy's reply
    void duplicate(bool answered);
    void unloaded(const std::string& model);
    // the Prometheus text format; the gauges are set from these readings first
    std::string scrape(size_t queue_depth, size_t in_flight, size_t matched_requesters);

private:
    std::shared_ptr<prometheus::Registry> registry_ = std::make_shared<prometheus::Registry>();
    prometheus::Family<prometheus::Counter>& requests_;
    prometheus::Family<prometheus::Histogram>& request_s_;
    prometheus::Family<prometheus::Histogram>& queue_s_;
    prometheus::Family<prometheus::Histogram>& preprocess_s_;
    prometheus::Family<prometheus::Histogram>& inference_s_;
    prometheus::Family<prometheus::Histogram>& batch_size_;
    prometheus::Family<prometheus::Counter>& non_finite_;
    prometheus::Family<prometheus::Gauge>& queue_depth_;
    prometheus::Family<prometheus::Gauge>& in_flight_;
    prometheus::Family<prometheus::Counter>& loads_;
    prometheus::Family<prometheus::Counter>& swaps_;
    prometheus::Family<prometheus::Counter>& load_failures_;
    prometheus::Family<prometheus::Counter>& duplicates_;
    prometheus::Family<prometheus::Gauge>& version_;
    prometheus::Family<prometheus::Gauge>& matched_;
    prometheus::Family<prometheus::Gauge>& rss_;
    prometheus::Family<prometheus::Counter>& cpu_;
    std::mutex versions_mutex_, scrape_mutex_;
    std::map<std::string, prometheus::Gauge*> version_of_;  // model -> its lit_model_version_info series
};

// latency buckets, seconds: 0.5 ms to 5 s, about 2x apart (robots replan at 2-20 Hz; ms matter)
const std::vector<double>& latency_buckets();

}  // namespace lit::server
