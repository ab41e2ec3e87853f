// openpi_client.cpp - openpi's protocol over a blocking Boost.Beast WebSocket (openpi_client.h).
#include "lit/openpi_client.h"

#include "lit/config.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include <regex>
#include <thread>

namespace lit {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct OpenpiClient::Impl {
    OpenpiClientOptions o;
    net::io_context ioc;
    websocket::stream<beast::tcp_stream> ws{ioc};
    beast::flat_buffer buffer;
    msg::ModelInfo model;

    // one frame back; text frames are the server's error messages
    std::string receive(bool& text) {
        buffer.clear();
        beast::get_lowest_layer(ws).expires_after(o.timeout);
        ws.read(buffer);
        text = ws.got_text();
        return beast::buffers_to_string(buffer.data());
    }
};

OpenpiClient::OpenpiClient(OpenpiClientOptions options) : impl_(std::make_unique<Impl>()) {
    impl_->o = std::move(options);
    const std::string& uri = impl_->o.uri;
    static const std::regex pattern(R"(ws://([^/:]+)(?::(\d+))?(/.*)?)");
    std::smatch m;
    if (!std::regex_match(uri, m, pattern)) throw Error("openpi uri '" + uri + "': expected ws://host[:port][/model]");
    const std::string host = m[1], port = m[2].matched ? std::string(m[2]) : "80", path = m[3].matched ? std::string(m[3]) : "/";
    try {
        auto& ws = impl_->ws;
        tcp::resolver resolver(impl_->ioc);
        const auto results = resolver.resolve(host, port);
        for (const auto give_up = std::chrono::steady_clock::now() + impl_->o.wait;;) {
            beast::error_code ec;
            beast::get_lowest_layer(ws).expires_after(impl_->o.timeout);
            beast::get_lowest_layer(ws).connect(results, ec);
            if (!ec) break;
            if (ec != net::error::connection_refused || std::chrono::steady_clock::now() >= give_up)
                throw beast::system_error(ec);
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        beast::get_lowest_layer(ws).socket().set_option(tcp::no_delay(true));
        ws.set_option(websocket::stream_base::decorator([key = impl_->o.api_key](websocket::request_type& req) {
            if (!key.empty()) req.set(beast::http::field::authorization, "Api-Key " + key);
        }));
        ws.binary(true);
        ws.handshake(host + ":" + port, path);
        bool text = false;
        const std::string first = impl_->receive(text);
        if (text) throw Error(first);
        impl_->model = openpi::decode_metadata(first);
    } catch (const beast::system_error& e) {
        throw Error("openpi server " + uri + ": " + e.code().message());
    } catch (const openpi::FrameError& e) {
        throw Error("openpi server " + uri + ": metadata: " + e.what());
    }
}

OpenpiClient::~OpenpiClient() {
    beast::error_code ignored;
    impl_->ws.close(websocket::close_code::normal, ignored);
}

const msg::ModelInfo& OpenpiClient::model() const { return impl_->model; }

InferResult OpenpiClient::infer(const Observation& obs) {
    InferResult out;
    out.attempts = 1;
    const std::string frame = openpi::encode_observation(to_request(obs), impl_->o.keys, impl_->o.send_seed);
    const auto start = std::chrono::steady_clock::now();
    try {
        beast::get_lowest_layer(impl_->ws).expires_after(impl_->o.timeout);
        impl_->ws.binary(true);
        impl_->ws.write(net::buffer(frame));
        bool text = false;
        const std::string reply = impl_->receive(text);
        out.latency_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
        if (text) {
            out.reply.status(msg::INVALID_ARGUMENT);
            out.reply.message(reply);
        } else {
            out.reply = openpi::decode_reply(reply);
        }
    } catch (const beast::system_error& e) {
        throw Error("openpi server " + impl_->o.uri + ": " + e.code().message());
    } catch (const openpi::FrameError& e) {
        throw Error("openpi server " + impl_->o.uri + ": reply: " + e.what());
    }
    return out;
}

}  // namespace lit
