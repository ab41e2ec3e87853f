// backends/lit.h - the `lit` backend: a LIT checkpoint run by the engine (lit/policy.h).
#pragma once

#include "backend.h"

#include "lit/policy.h"

namespace lit::server {

class LitBackend final : public Backend {
public:
    explicit LitBackend(std::shared_ptr<const Policy> policy);
    const char* kind() const override { return "lit"; }
    const ModelShape& shape() const override { return shape_; }
    const std::string& version() const override { return version_; }
    PreparedInput prepare(const Observation& obs) const override;
    std::vector<ActionChunk> infer(std::span<PreparedInput> batch, int threads) const override;
    const Policy& policy() const { return *policy_; }

private:
    std::shared_ptr<const Policy> policy_;
    ModelShape shape_;
    std::string version_;
};

}  // namespace lit::server
