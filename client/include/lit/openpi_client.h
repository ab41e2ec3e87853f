// openpi_client.h - a robot's side of openpi's WebSocket protocol in C++ (what openpi_client.WebsocketClientPolicy
// does in Python): one connection, one request at a time, to lit-server's front end or any openpi server.
//
//   lit::OpenpiClient c({.uri = "ws://localhost:8000"});       // reads the server's metadata
//   lit::InferResult r = c.infer(obs);                          // r.reply.actions(): (horizon, action_dim)
// An error the server answers as text comes back as a reply with status INVALID_ARGUMENT and the text as its
// message; a broken connection throws lit::Error.
#pragma once

#include "lit/client.h"
#include "lit/openpi.h"

#include <chrono>
#include <memory>
#include <string>

namespace lit {

struct OpenpiClientOptions {
    std::string uri = "ws://127.0.0.1:8000";  // ws://host:port[/model]
    std::string api_key;                       // sent as "Authorization: Api-Key <key>" when set
    openpi::Keys keys;                         // which openpi key carries each camera, the state, the instruction
    bool send_seed = true;                     // lit-serve's "seed" extension: the observation's seed travels
    std::chrono::milliseconds timeout{10000};  // connect, and each request
    std::chrono::milliseconds wait{0};         // keep trying a server that refuses connections (still starting)
};

class OpenpiClient {
public:
    explicit OpenpiClient(OpenpiClientOptions options);  // connects; throws lit::Error naming the uri
    ~OpenpiClient();
    OpenpiClient(const OpenpiClient&) = delete;
    OpenpiClient& operator=(const OpenpiClient&) = delete;

    const msg::ModelInfo& model() const;  // from the metadata frame
    InferResult infer(const Observation& obs);

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace lit
