// websocket.cpp - the openpi front end's sockets (websocket.h): Boost.Beast, one strand per connection.
#include "websocket.h"

#include "lit/config.h"
#include "lit/quote.h"

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <spdlog/spdlog.h>

#include <atomic>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace lit::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

using Clock = std::chrono::steady_clock;
constexpr auto handshake_timeout = std::chrono::seconds(10);

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

class Session : public std::enable_shared_from_this<Session> {
public:
    Session(tcp::socket socket, const WebsocketOptions& o, const WebsocketHandlers& h, std::string client_id)
        : ws_(std::move(socket)), o_(o), h_(h), client_id_(std::move(client_id)) {}

    void start() {
        // the upgrade request is read by hand first: its path names the model, its header the API key
        parser_.emplace();
        parser_->body_limit(8192);
        beast::get_lowest_layer(ws_).expires_after(handshake_timeout);
        http::async_read(beast::get_lowest_layer(ws_), buffer_, *parser_,
                         [self = shared_from_this()](beast::error_code ec, size_t) { self->on_upgrade_request(ec); });
    }

    // from any thread: close once the replies already posted are written
    void close() {
        net::post(ws_.get_executor(), [self = shared_from_this()] {
            self->closing_ = true;
            if (!self->open_) return beast::get_lowest_layer(self->ws_).close();
            if (self->outbox_.empty()) self->send_close();
        });
    }

private:
    struct Outgoing {
        bool text;
        std::string bytes;
    };

    void on_upgrade_request(beast::error_code ec) {
        if (ec) return;  // the peer went away or never spoke
        const auto& req = parser_->get();
        const std::string target(req.target());
        if (!websocket::is_upgrade(req)) {
            if (target == "/healthz") return respond(http::status::ok, "OK\n");
            return respond(http::status::upgrade_required, "this is lit-server's openpi WebSocket front end\n");
        }
        if (!o_.api_key.empty() && req[http::field::authorization] != "Api-Key " + o_.api_key) {
            spdlog::warn("websocket {}: refused, wrong or missing API key", client_id_);
            return respond(http::status::unauthorized, "wrong or missing API key (Authorization: Api-Key <key>)\n");
        }
        const std::string model = target.size() > 1 ? target.substr(1) : "";
        const auto info = h_.resolve(model);
        if (!info) return respond(http::status::not_found, "unknown model " + quote(model) + "\n");
        model_ = model, model_name_ = info->name();
        const auto keys = o_.model_keys.find(info->name());
        keys_ = keys == o_.model_keys.end() ? o_.keys : keys->second;
        beast::get_lowest_layer(ws_).expires_never();  // the websocket's own timeouts take over
        websocket::stream_base::timeout t{};
        t.handshake_timeout = handshake_timeout;
        t.idle_timeout = o_.idle_timeout;
        t.keep_alive_pings = true;
        ws_.set_option(t);
        ws_.read_message_max(o_.max_frame_bytes);
        ws_.auto_fragment(false);
        ws_.async_accept(req, [self = shared_from_this(), metadata = openpi::encode_metadata(*info, h_.server_id, keys_)](
                                  beast::error_code ec) mutable {
            if (ec) return;
            self->open_ = true;
            spdlog::debug("websocket {}: open, model {}", self->client_id_, quote(self->model_));
            self->send(false, std::move(metadata));
            self->read();
        });
    }

    void respond(http::status status, std::string body) {
        auto res = std::make_shared<http::response<http::string_body>>(status, 11);
        res->set(http::field::content_type, "text/plain");
        res->keep_alive(false);
        res->body() = std::move(body);
        res->prepare_payload();
        http::async_write(beast::get_lowest_layer(ws_), *res, [self = shared_from_this(), res](beast::error_code, size_t) {
            beast::error_code ignored;
            beast::get_lowest_layer(self->ws_).socket().shutdown(tcp::socket::shutdown_send, ignored);
        });
    }

    void read() {
        if (reading_ || closing_ || in_flight_ >= o_.max_in_flight) return;
        reading_ = true;
        ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t n) { self->on_frame(ec, n); });
    }

    void on_frame(beast::error_code ec, size_t n) {
        reading_ = false;
        if (ec) {
            if (ec != websocket::error::closed && ec != net::error::operation_aborted)
                spdlog::info("websocket {}: closed ({})", client_id_, ec.message());
            open_ = false;
            return;
        }
        const auto arrival = Clock::now();
        const bool text = ws_.got_text();
        const std::string frame = beast::buffers_to_string(buffer_.data());
        buffer_.consume(n);
        if (text) return refuse("a text frame; openpi observations are binary msgpack frames", arrival);
        openpi::Frame f;
        try {
            f = openpi::decode_frame(frame, keys_);
        } catch (const openpi::FrameError& e) {
            return refuse(e.what(), arrival);
        }
        if (!f.control.empty()) {  // episode boundaries: nothing to compute, the engine keeps no episode state
            send(false, openpi::encode_ack(f.control));
            return read();
        }
        msg::Request& r = f.request;
        r.client_id(client_id_);
        r.request_id(++requests_);
        r.model(model_);
        if (!f.has_seed) r.seed(std::hash<std::string>{}(client_id_) ^ (requests_ * 0x9E3779B97F4A7C15ull));
        ++in_flight_;
        h_.submit(std::move(r), [self = shared_from_this(), arrival](const msg::Reply& reply) {
            const double server_ms = ms_since(arrival);
            net::post(self->ws_.get_executor(), [self, reply, server_ms, arrival] {
                --self->in_flight_;
                if (reply.status() == msg::OK) self->send(false, openpi::encode_reply(reply, server_ms, self->prev_total_ms_));
                else self->send(true, openpi::error_text(reply));
                self->prev_total_ms_ = ms_since(arrival);  // openpi's prev_total_ms: the last frame's whole cycle
                self->read();
            });
        });
        read();
    }

    // an INVALID_ARGUMENT text frame for a frame that never became a request; counted like any error reply
    void refuse(const std::string& why, Clock::time_point arrival) {
        send(true, "INVALID_ARGUMENT: " + why);
        if (h_.refused) h_.refused(model_name_, ms_since(arrival) / 1e3);
        read();
    }

    void send(bool text, std::string bytes) {
        if (!open_) return;
        outbox_.push_back({text, std::move(bytes)});
        if (outbox_.size() == 1) write_front();
    }

    void write_front() {
        ws_.text(outbox_.front().text);
        ws_.async_write(net::buffer(outbox_.front().bytes), [self = shared_from_this()](beast::error_code ec, size_t) {
            self->outbox_.pop_front();
            if (ec) {
                self->open_ = false;
                self->outbox_.clear();
                return;
            }
            if (!self->outbox_.empty()) return self->write_front();
            if (self->closing_) self->send_close();
        });
    }

    void send_close() {
        if (!open_) return;
        open_ = false;
        ws_.async_close(websocket::close_code::going_away, [self = shared_from_this()](beast::error_code) {});
    }

    websocket::stream<beast::tcp_stream> ws_;
    const WebsocketOptions& o_;
    const WebsocketHandlers& h_;
    const std::string client_id_;
    std::optional<http::request_parser<http::string_body>> parser_;
    beast::flat_buffer buffer_;
    std::string model_;       // as the path names it ("" for the default)
    std::string model_name_;  // the model's own name, for the counters
    openpi::Keys keys_;
    std::deque<Outgoing> outbox_;
    uint64_t requests_ = 0;
    int in_flight_ = 0;
    double prev_total_ms_ = -1;
    bool open_ = false, reading_ = false, closing_ = false;
};

}  // namespace

struct WebsocketServer::Impl {
    WebsocketOptions o;
    WebsocketHandlers h;
    net::io_context ioc;
    tcp::acceptor acceptor{ioc};
    std::mutex mutex;
    std::vector<std::weak_ptr<Session>> sessions;
    uint64_t accepted = 0;
    std::vector<std::thread> threads;
    std::optional<net::executor_work_guard<net::io_context::executor_type>> work{ioc.get_executor()};

    void accept() {
        acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
            if (ec == net::error::operation_aborted) return;  // closed: shutting down
            if (!ec) {
                beast::error_code ignored;
                const auto peer = socket.remote_endpoint(ignored);
                auto s = std::make_shared<Session>(std::move(socket), o, h,
                                                   "ws-" + std::to_string(++accepted) + "@" + peer.address().to_string() +
                                                       ":" + std::to_string(peer.port()));
                {
                    std::lock_guard lock(mutex);
                    std::erase_if(sessions, [](const auto& w) { return w.expired(); });
                    sessions.push_back(s);
                }
                s->start();
            }
            accept();
        });
    }
};

WebsocketServer::WebsocketServer(WebsocketOptions options, WebsocketHandlers handlers) : impl_(std::make_unique<Impl>()) {
    impl_->o = std::move(options);
    impl_->h = std::move(handlers);
    auto& a = impl_->acceptor;
    try {
        const tcp::endpoint at(net::ip::make_address(impl_->o.address), uint16_t(impl_->o.port));
        a.open(at.protocol());
        a.set_option(net::socket_base::reuse_address(true));
        a.bind(at);
        a.listen();
    } catch (const std::exception& e) {
        throw Error("cannot serve WebSocket on " + impl_->o.address + ":" + std::to_string(impl_->o.port) + ": " +
                    e.what() + " (in use? give each server on a host its own websocket.port (--websocket-port), or 0 to turn it off)");
    }
    impl_->accept();
    for (int i = 0; i < std::max(1, impl_->o.io_threads); ++i) impl_->threads.emplace_back([this] { impl_->ioc.run(); });
}

WebsocketServer::~WebsocketServer() {
    net::post(impl_->ioc, [this] { impl_->acceptor.close(); });
    {
        std::lock_guard lock(impl_->mutex);
        for (auto& w : impl_->sessions)
            if (auto s = w.lock()) s->close();
    }
    impl_->work.reset();
    // the closing handshakes finish on their own; a peer that never answers is cut off after 2 s
    const auto give_up = Clock::now() + std::chrono::seconds(2);
    while (!impl_->ioc.stopped() && Clock::now() < give_up) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    impl_->ioc.stop();
    for (auto& t : impl_->threads) t.join();
}

int WebsocketServer::port() const { return impl_->acceptor.local_endpoint().port(); }

size_t WebsocketServer::connections() const {
    std::lock_guard lock(impl_->mutex);
    return size_t(std::count_if(impl_->sessions.begin(), impl_->sessions.end(), [](const auto& w) { return !w.expired(); }));
}

}  // namespace lit::server
