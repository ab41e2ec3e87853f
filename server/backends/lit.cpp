// backends/lit.cpp - the engine behind the backend interface: its PreparedObservation travels as the input.
#include "backends/lit.h"

namespace lit::server {

ModelShape shape_of(const ModelConfig& c) {
    return {c.cameras, c.image_size, c.state_dim, c.action_dim, c.horizon};
}

LitBackend::LitBackend(std::shared_ptr<const Policy> policy)
    : policy_(std::move(policy)), shape_(shape_of(policy_->config())), version_(content_hash_of(policy_->checkpoint().bytes())) {}

std::shared_ptr<const Backend> load_lit(const std::string& path, const BackendOptions& o) {
    return std::make_shared<LitBackend>(Policy::load(path, o.limits, o.storage, o.precision));
}

PreparedInput LitBackend::prepare(const Observation& obs) const {
    auto p = std::make_shared<PreparedObservation>(policy_->prepare(obs));
    PreparedInput in;
    in.by = this;
    in.result = p->result;
    if (p->ok()) in.input = std::move(p);
    return in;
}

std::vector<ActionChunk> LitBackend::infer(std::span<PreparedInput> batch, int) const {
    // the OpenMP team size is already the caller's (EngineThreads::apply)
    std::vector<PreparedObservation> prepared;
    prepared.reserve(batch.size());
    for (auto& in : batch) {
        if (in.by != this || !in.input) {
            prepared.emplace_back();  // the engine answers it with an internal error
            prepared.back().result.status = Status::internal;
            prepared.back().result.error = "input prepared by another model version";
            continue;
        }
        prepared.push_back(std::move(*std::static_pointer_cast<PreparedObservation>(in.input)));
        in.input.reset();
    }
    return policy_->infer(std::span(prepared));
}

}  // namespace lit::server
