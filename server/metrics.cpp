// metrics.cpp - the Prometheus registry of lit-server.
#include "metrics.h"

#include "lit/threads.h"

#include <prometheus/text_serializer.h>

#include <fstream>
#include <unistd.h>

namespace lit::server {

namespace P = prometheus;

const std::vector<double>& latency_buckets() {
    static const std::vector<double> b = {0.0005, 0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.03,
                                          0.05,   0.075, 0.1,   0.2,   0.5,   1.0,    2.0,  5.0};
    return b;
}

namespace {

const std::vector<double>& batch_buckets() {
    static const std::vector<double> b = {1, 2, 4, 8, 16, 32, 64, 128};
    return b;
}

// resident set of this process, from /proc/self/statm
double rss_bytes() {
    std::ifstream statm("/proc/self/statm");
    long pages = 0, resident = 0;
    statm >> pages >> resident;
    return double(resident) * double(sysconf(_SC_PAGESIZE));
}

}  // namespace

Metrics::Metrics()
    : requests_(P::BuildCounter().Name("lit_requests_total").Help("Replies written, by model asked for, version that answered and status").Register(*registry_)),
      request_s_(P::BuildHistogram().Name("lit_request_duration_seconds").Help("Arrival to reply written").Register(*registry_)),
      queue_s_(P::BuildHistogram().Name("lit_queue_duration_seconds").Help("Arrival to the start of the request's batch").Register(*registry_)),
      preprocess_s_(P::BuildHistogram().Name("lit_preprocess_duration_seconds").Help("Decoding, resizing and tokenising of one request").Register(*registry_)),
      inference_s_(P::BuildHistogram().Name("lit_inference_duration_seconds").Help("Forward pass of the request's batch").Register(*registry_)),
      batch_size_(P::BuildHistogram().Name("lit_batch_size").Help("Requests per engine pass").Register(*registry_)),
      non_finite_(P::BuildCounter().Name("lit_non_finite_chunks_total").Help("Computed chunks with a NaN or infinite value, answered INTERNAL instead of OK").Register(*registry_)),
      queue_depth_(P::BuildGauge().Name("lit_queue_depth").Help("Requests waiting for a batch").Register(*registry_)),
      in_flight_(P::BuildGauge().Name("lit_in_flight").Help("Requests in a batch being computed").Register(*registry_)),
      loads_(P::BuildCounter().Name("lit_model_loads_total").Help("Checkpoints loaded, swaps included").Register(*registry_)),
      swaps_(P::BuildCounter().Name("lit_model_swaps_total").Help("Loads that replaced a served version").Register(*registry_)),
      load_failures_(P::BuildCounter().Name("lit_model_load_failures_total").Help("Checkpoints refused; the old version kept serving").Register(*registry_)),
      duplicates_(P::BuildCounter().Name("lit_duplicate_requests_total").Help("Resent requests (same client and request id), never computed twice: dropped while the first is in flight, or answered from its reply").Register(*registry_)),
      version_(P::BuildGauge().Name("lit_model_version_info").Help("1 for the version each model serves now").Register(*registry_)),
      matched_(P::BuildGauge().Name("lit_dds_matched_requesters").Help("Client reply readers matched by the reply writer").Register(*registry_)),
      rss_(P::BuildGauge().Name("process_resident_memory_bytes").Help("Resident memory size in bytes").Register(*registry_)),
      cpu_(P::BuildCounter().Name("process_cpu_seconds_total").Help("User and system CPU time spent in seconds").Register(*registry_)) {}

void Metrics::reply(const std::string& model, const std::string& version, msg::StatusCode status, double seconds) {
    requests_.Add({{"model", model}, {"version", version}, {"status", wire::to_string(status)}}).Increment();
    request_s_.Add({{"model", model}}, latency_buckets()).Observe(seconds);
}

void Metrics::computed(const std::string& model, double queue_s, double preprocess_s, double inference_s) {
    queue_s_.Add({{"model", model}}, latency_buckets()).Observe(queue_s);
    preprocess_s_.Add({{"model", model}}, latency_buckets()).Observe(preprocess_s);
    inference_s_.Add({{"model", model}}, latency_buckets()).Observe(inference_s);
}

void Metrics::batch(const std::string& model, size_t size) {
    batch_size_.Add({{"model", model}}, batch_buckets()).Observe(double(size));
}

void Metrics::non_finite(const std::string& model) { non_finite_.Add({{"model", model}}).Increment(); }

void Metrics::loaded(const std::string& model, const std::string& version, bool swap) {
    loads_.Add({{"model", model}}).Increment();
    if (swap) swaps_.Add({{"model", model}}).Increment();
    std::lock_guard lock(versions_mutex_);
    if (auto it = version_of_.find(model); it != version_of_.end()) version_.Remove(it->second);
    auto& g = version_.Add({{"model", model}, {"version", version}});
    g.Set(1);
    version_of_[model] = &g;
}

void Metrics::load_failed(const std::string& model) { load_failures_.Add({{"model", model}}).Increment(); }

void Metrics::duplicate(bool answered) { duplicates_.Add({{"outcome", answered ? "answered" : "in_flight"}}).Increment(); }

void Metrics::unloaded(const std::string& model) {
    std::lock_guard lock(versions_mutex_);
    if (auto it = version_of_.find(model); it != version_of_.end()) {
        version_.Remove(it->second);
        version_of_.erase(it);
    }
}

std::string Metrics::scrape(size_t queue_depth, size_t in_flight, size_t matched_requesters) {
    std::lock_guard lock(scrape_mutex_);  // scrapes may come in parallel; the CPU counter is read, then raised
    queue_depth_.Add({}).Set(double(queue_depth));
    in_flight_.Add({}).Set(double(in_flight));
    matched_.Add({}).Set(double(matched_requesters));
    rss_.Add({}).Set(rss_bytes());
    const double cpu = double(self_cpu_ticks()) / double(sysconf(_SC_CLK_TCK));
    auto& c = cpu_.Add({});
    if (cpu > c.Value()) c.Increment(cpu - c.Value());  // a counter, set to the kernel's running total
    return P::TextSerializer().Serialize(registry_->Collect());
}

}  // namespace lit::server
