// request.h - the server's view of the wire types: a model's published metadata and a request's
// conversion into the engine's Observation. The server (service.cpp, registry.cpp) and the request fuzz
// target (tests/fuzz/fuzz_request.cpp) both call these, so the fuzzer drives the server's own code.
#pragma once

#include "lit/policy.h"
#include "lit/wire.h"

#include <string>

namespace lit::server {

// the ModelInfo the server publishes (and validates requests against) for a loaded model.
msg::ModelInfo model_info(const std::string& name, const std::string& version, const ModelConfig& config);

// the engine's view of a request that passed wire::check_request; image bytes stay in the request,
// which must outlive the Observation. Encodings outside the IDL enum map to raw RGB8 (check_request
// refuses them before this is called).
Observation observation_of(const msg::Request& request);

}  // namespace lit::server
