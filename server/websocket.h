// websocket.h - lit-server's openpi front end: a WebSocket server (Boost.Beast) speaking openpi's protocol
// (openpi.h), feeding the same request path, batcher and registry as DDS.
//
//   ws://address:port/         the default model;  ws://address:port/<model>  a named one
//   GET /healthz               200 "OK\n", as openpi's server answers
// Threads: `io_threads` run every socket; a frame is decoded there and handed to `submit`, which must not block
// (the server queues it for its batch workers). Replies come back on any thread and are posted to the
// connection's strand. Each connection has at most `max_in_flight` frames submitted and unanswered: past that it
// stops reading (TCP pushes back), so one fast sender cannot fill the queue others share. A frame over
// `max_frame_bytes` closes that connection (1009), an idle one is closed after `idle_timeout`; an API key, when
// set, is checked on the upgrade request before any work, and a wrong one gets 401. Errors in a frame are
// answered as text frames and the connection stays open.
#pragma once

#include "lit/openpi.h"

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace lit::server {

struct WebsocketOptions {
    std::string address = "127.0.0.1";  // 0.0.0.0 for robots on other hosts
    int port = 0;                        // 0: off (openpi's own servers use 8000)
    std::string api_key;                 // empty: none asked
    size_t max_frame_bytes = 16u << 20;  // two 224x224 RGB frames are 0.3 MB
    int max_in_flight = 4;               // per connection
    std::chrono::seconds idle_timeout{120};
    int io_threads = 1;
    openpi::Keys keys;                         // every model's, unless it has its own
    std::map<std::string, openpi::Keys> model_keys;  // model name -> its keys
};

using ReplySink = std::function<void(const msg::Reply&)>;

struct WebsocketHandlers {
    // the model a connection's path names ("" = the default), or nothing when no such model is loaded
    std::function<std::optional<msg::ModelInfo>(const std::string& model)> resolve;
    // queues a request; `reply` is called exactly once, on any thread, with its reply (OK or not)
    std::function<void(msg::Request&& request, ReplySink reply)> submit;
    // a frame answered with an error before it became a request (a text frame, not msgpack, fields that do not
    // decode), for the server's counters: `model` is the connection's, `seconds` arrival -> error sent
    std::function<void(const std::string& model, double seconds)> refused;
    std::string server_id;
};

class WebsocketServer {
public:
    // binds and starts serving; throws Error naming address and port when it cannot.
    WebsocketServer(WebsocketOptions options, WebsocketHandlers handlers);
    // closes every connection (after the replies already posted to it are sent) and joins the I/O threads.
    ~WebsocketServer();
    WebsocketServer(const WebsocketServer&) = delete;
    WebsocketServer& operator=(const WebsocketServer&) = delete;

    int port() const;
    size_t connections() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace lit::server
