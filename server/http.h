// http.h - lit-server's HTTP side, for operators and orchestrators (Triton's health and metrics endpoints):
//   GET /healthz    200 "ok" while the process serves HTTP at all (liveness)
//   GET /readyz     200 "ready", or 503 with the reason: no model loaded, draining (readiness)
//   GET /metrics    the Prometheus text format (metrics.h)
//   GET /v1/models  JSON: every model's name, version, path, load time and shapes
//   anything else   404, with a body naming these
// served by cpp-httplib on its own threads; the handlers are called on those threads.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <thread>

namespace httplib {
class Server;
}

namespace lit::server {

struct HttpHandlers {
    std::function<std::string()> not_ready;  // "" when ready, else why not
    std::function<std::string()> metrics;
    std::function<std::string()> models_json;
};

class HttpEndpoints {
public:
    // binds address:port and starts serving; throws Error naming both when it cannot (port in use...).
    HttpEndpoints(const std::string& address, int port, HttpHandlers handlers);
    ~HttpEndpoints();  // stops serving and joins
    HttpEndpoints(const HttpEndpoints&) = delete;
    HttpEndpoints& operator=(const HttpEndpoints&) = delete;

private:
    std::unique_ptr<httplib::Server> http_;
    HttpHandlers handlers_;
    std::thread thread_;
};

}  // namespace lit::server
