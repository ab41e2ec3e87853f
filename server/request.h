// request.h - the server's view of the wire types: a model's published metadata, the arrival checks and a request's
// conversion into the engine's Observation. The server (service.cpp, registry.cpp) and the request fuzz
// target (tests/fuzz/fuzz_request.cpp) both call these, so the fuzzer drives the server's own code.
#pragma once

#include "backend.h"

#include "lit/policy.h"
#include "lit/wire.h"

#include <string>

namespace lit::server {

// the ModelInfo the server publishes (and validates requests against) for a loaded model.
msg::ModelInfo model_info(const std::string& name, const std::string& version, const ModelShape& shape);

// the two decisions on arrival before any validation: a request for another replica (an empty server_id is for
// any) is ignored; a handshake ping (lit.idl: no images, state or instruction) is answered OK at once.
bool addressed_elsewhere(const msg::Request& request, const std::string& server_id);
bool is_ping(const msg::Request& request);

// the engine's view of a request that passed wire::check_request; image bytes stay in the request,
// which must outlive the Observation. Encodings outside the IDL enum map to raw RGB8 (check_request
// refuses them before this is called).
Observation observation_of(const msg::Request& request);

}  // namespace lit::server
