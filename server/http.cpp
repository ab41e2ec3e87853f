// http.cpp - health, readiness, metrics and model list over HTTP (cpp-httplib).
#include "http.h"

#include "lit/config.h"
#include "lit/quote.h"

#include <httplib.h>

namespace lit::server {

HttpEndpoints::HttpEndpoints(const std::string& address, int port, HttpHandlers handlers)
    : http_(std::make_unique<httplib::Server>()), handlers_(std::move(handlers)) {
    http_->Get("/healthz", [](const httplib::Request&, httplib::Response& res) { res.set_content("ok\n", "text/plain"); });
    http_->Get("/readyz", [this](const httplib::Request&, httplib::Response& res) {
        const std::string why = handlers_.not_ready();
        res.status = why.empty() ? 200 : 503;
        res.set_content(why.empty() ? "ready\n" : why + "\n", "text/plain");
    });
    http_->Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
        res.set_content(handlers_.metrics(), "text/plain; version=0.0.4");
    });
    http_->Get("/v1/models", [this](const httplib::Request&, httplib::Response& res) {
        res.set_content(handlers_.models_json(), "application/json");
    });
    // cpp-httplib's default options add SO_REUSEPORT, with which a second server binds a served port and the two
    // share its requests at random: SO_REUSEADDR only, so a served port is refused like any other taken one
    http_->set_socket_options([](socket_t sock) {
        const int yes = 1;
        setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    // cpp-httplib answers an unknown path with an empty 404: say what is served
    http_->set_error_handler([](const httplib::Request& req, httplib::Response& res) {
        if (res.status == 404)
            res.set_content("no endpoint " + quote(req.path) + "; served: /healthz /readyz /metrics /v1/models\n",
                            "text/plain");
    });
    if (!http_->bind_to_port(address.c_str(), port))
        throw Error("cannot serve HTTP on " + address + ":" + std::to_string(port) +
                    " (in use? give each server on a host its own http.port (--http-port), or 0 to turn it off)");
    thread_ = std::thread([this] { http_->listen_after_bind(); });
}

HttpEndpoints::~HttpEndpoints() {
    http_->stop();
    if (thread_.joinable()) thread_.join();
}

}  // namespace lit::server
