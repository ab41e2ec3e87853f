// client.cpp - discovery, replica choice, request/reply matching, retries.
#include "lit/client.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <thread>

namespace lit {

namespace {

using Clock = std::chrono::steady_clock;
// a server whose metadata or status is older than this is not chosen (status comes every second)
constexpr auto stale_after = std::chrono::seconds(3);

std::string default_client_id() {
    static std::atomic<int> counter{0};
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    return std::string(host) + "-" + std::to_string(getpid()) + "-" + std::to_string(counter++);
}

msg::Encoding encoding_of(ImageEncoding e) {
    return e == ImageEncoding::jpeg ? msg::JPEG : e == ImageEncoding::png ? msg::PNG : msg::RAW_RGB8;
}

}  // namespace

Client::Client(ClientOptions options) : o_(std::move(options)) {
    if (o_.client_id.empty()) o_.client_id = default_client_id();
    dds_ = o_.participant ? o_.participant : wire::Participant::create(o_.dds);
    requests_ = dds_->writer<msg::Request>();
    request_writer_ = requests_->guid();
    replies_ = dds_->reader<msg::Reply>([this](const msg::Reply& r) { on_reply(r); });
    metadata_ = dds_->reader<msg::Metadata>([this](const msg::Metadata& m) { on_metadata(m); });
    status_ = dds_->reader<msg::ServerStatus>([this](const msg::ServerStatus& s) { on_status(s); });
}

Client::~Client() {
    replies_.reset();
    metadata_.reset();
    status_.reset();
    control_replies_.reset();
}

void Client::on_reply(const msg::Reply& r) {
    // every client sees every reply; ours answer our request writer (another client may share our client_id)
    if (r.requester() != request_writer_ || r.client_id() != o_.client_id) return;
    std::lock_guard lock(mutex_);
    auto it = pending_.find(r.request_id());
    if (it == pending_.end()) return;  // a late reply to an attempt we gave up on
    it->second.set_value(r);
    pending_.erase(it);
}

void Client::on_metadata(const msg::Metadata& m) {
    std::lock_guard lock(mutex_);
    Server& s = servers_[m.server_id()];
    s.metadata = m;
    s.seen = Clock::now();
}

void Client::on_status(const msg::ServerStatus& st) {
    std::lock_guard lock(mutex_);
    auto it = servers_.find(st.server_id());
    if (it == servers_.end()) return;  // metadata first: it says what the server hosts
    it->second.status = st;
    it->second.seen = Clock::now();
    it->second.timed_out = false;
}

bool Client::alive(const Server& s) const { return Clock::now() - s.seen < stale_after; }

bool Client::wait_matched(Clock::time_point until) const {
    for (;;) {
        size_t live = 0;
        {
            std::lock_guard lock(mutex_);
            for (const auto& [_, s] : servers_) live += alive(s);
        }
        // both directions must have matched, or the first reply is lost (volatile QoS)
        if (live > 0 && requests_->matched() >= 1 && replies_->matched() >= 1) return true;
        if (Clock::now() >= until) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
}

bool Client::wait_for_server(std::chrono::milliseconds timeout, size_t n_servers) {
    const auto until = Clock::now() + timeout;
    for (;;) {
        size_t live = 0;
        {
            std::lock_guard lock(mutex_);
            for (const auto& [_, s] : servers_) live += alive(s);
        }
        if (live >= n_servers && requests_->matched() >= int(n_servers) && replies_->matched() >= int(n_servers))
            break;
        if (Clock::now() >= until) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    // matched here does not yet mean matched at the server (a Cyclone client and a Fast DDS server can
    // take ~1 s): ping every server on the policy topics until it answers, so the first request is not lost
    for (const auto& id : servers()) {
        bool answered = false;
        while (!answered && Clock::now() < until) answered = ping(id, std::min(Clock::now() + std::chrono::milliseconds(100), until));
        if (!answered) return false;
    }
    return true;
}

bool Client::ping(const std::string& server_id, Clock::time_point until) {
    msg::Request r;
    r.client_id(o_.client_id);
    r.server_id(server_id);
    std::future<msg::Reply> reply;
    {
        std::lock_guard lock(mutex_);
        r.request_id(next_id_++);
        reply = pending_[r.request_id()].get_future();
    }
    requests_->write(r);
    if (reply.wait_until(until) == std::future_status::ready) return true;
    std::lock_guard lock(mutex_);
    pending_.erase(r.request_id());
    return false;
}

std::vector<std::string> Client::servers() const {
    std::lock_guard lock(mutex_);
    std::vector<std::string> v;
    for (const auto& [id, s] : servers_)
        if (alive(s)) v.push_back(id);
    return v;
}

std::optional<msg::ServerStatus> Client::status(const std::string& server_id) const {
    std::lock_guard lock(mutex_);
    auto it = servers_.find(server_id);
    return it == servers_.end() ? std::nullopt : it->second.status;
}

std::optional<msg::ModelInfo> Client::model_info(const std::string& model) const {
    std::lock_guard lock(mutex_);
    for (const auto& [_, s] : servers_) {
        if (!alive(s)) continue;
        const std::string& name = model.empty() ? s.metadata.default_model() : model;
        for (const auto& m : s.metadata.models())
            if (m.name() == name) return m;
    }
    return std::nullopt;
}

std::string Client::check(const Observation& obs) const {
    const auto info = model_info(o_.model);
    if (!info) return "no live server announces model '" + (o_.model.empty() ? "<default>" : o_.model) + "'";
    return wire::check_request(*info, encode(obs));
}

msg::Request to_request(const Observation& obs) {
    msg::Request r;
    for (const auto& img : obs.images) {
        msg::Image m;
        m.camera(img.camera);
        m.encoding(encoding_of(img.encoding));
        m.width(uint32_t(img.width));
        m.height(uint32_t(img.height));
        m.data(std::vector<uint8_t>(img.bytes.begin(), img.bytes.end()));
        r.images().push_back(std::move(m));
    }
    r.state(obs.state);
    r.instruction(obs.instruction);
    r.seed(obs.seed);
    return r;
}

msg::Request Client::encode(const Observation& obs) const {
    msg::Request r = to_request(obs);
    r.client_id(o_.client_id);
    r.model(o_.model);
    return r;
}

// the live server with the fewest requests waiting (its queue plus ours in flight), among those that
// announce the model; when none does, any live server, whose UNKNOWN_MODEL reply then says so.
std::string Client::pick_server(const std::string& avoid) {
    std::lock_guard lock(mutex_);
    std::vector<std::pair<double, std::string>> candidates;
    for (const auto& [id, s] : servers_) {
        if (!alive(s)) continue;
        const std::string& name = o_.model.empty() ? s.metadata.default_model() : o_.model;
        const auto& ms = s.metadata.models();
        const bool has = std::any_of(ms.begin(), ms.end(), [&](const msg::ModelInfo& m) { return m.name() == name; });
        const double load = double(s.in_flight) + (s.status ? double(s.status->queue_depth()) : 0.0);
        candidates.emplace_back(load + (has ? 0.0 : 1e12) + (id == avoid || s.timed_out ? 1e9 : 0.0), id);
    }
    if (candidates.empty()) return {};
    // ties rotate, so equal replicas share the load
    std::rotate(candidates.begin(), candidates.begin() + std::ptrdiff_t(round_robin_++ % candidates.size()),
                candidates.end());
    const auto best = std::min_element(candidates.begin(), candidates.end(),
                                       [](const auto& a, const auto& b) { return a.first < b.first; });
    return best->second;
}

InferResult Client::infer(const Observation& obs) { return send(encode(obs)); }

std::future<InferResult> Client::infer_async(const Observation& obs) {
    return std::async(std::launch::async, [this, r = encode(obs)]() mutable { return send(std::move(r)); });
}

msg::Reply Client::local_reply(msg::StatusCode status, std::string message) const {
    msg::Reply r;
    r.client_id(o_.client_id);
    r.status(status);
    r.message(std::move(message));
    return r;
}

// one attempt at one server: its reply, or a local one (empty server_id) saying why none came.
msg::Reply Client::attempt(msg::Request& request, const std::string& server, Clock::time_point until) {
    std::future<msg::Reply> reply;
    {
        std::lock_guard lock(mutex_);
        if (pending_.size() >= size_t(o_.max_in_flight))
            return local_reply(msg::BUSY, "not sent: " + std::to_string(pending_.size()) +
                                              " requests of this client wait for replies (max_in_flight)");
        request.request_id(next_id_++);
        reply = pending_[request.request_id()].get_future();
        ++servers_[server].in_flight;
    }
    request.server_id(server);
    request.deadline_ns(wire::now_ns() + std::chrono::nanoseconds(o_.timeout).count());
    const bool written = requests_->write(request);
    const bool answered = written && reply.wait_until(until) == std::future_status::ready;
    {
        std::lock_guard lock(mutex_);
        Server& s = servers_[server];
        --s.in_flight;
        s.timed_out |= written && !answered;
        if (!answered) pending_.erase(request.request_id());
    }
    if (answered) return reply.get();
    if (!written) return local_reply(msg::BUSY, "not sent: the DDS writer refused the request to " + server);
    return local_reply(msg::DEADLINE_EXCEEDED,
                       "no reply from " + server + " within " + std::to_string(o_.timeout.count()) + " ms");
}

InferResult Client::send(msg::Request request) {
    InferResult result;
    std::string last_server;
    auto backoff = o_.backoff;
    for (result.attempts = 1;; ++result.attempts) {
        const auto start = Clock::now();
        const auto until = start + o_.timeout;
        const std::string server = wait_matched(until) ? pick_server(last_server) : std::string();
        if (server.empty()) {
            std::this_thread::sleep_until(until);
            result.reply = local_reply(msg::DEADLINE_EXCEEDED, "no live server within " + std::to_string(o_.timeout.count()) + " ms");
        } else {
            result.reply = attempt(request, server, until);
        }
        result.latency_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
        const bool answered = !result.reply.server_id().empty();
        if (answered && result.reply.status() != msg::BUSY) return result;
        if (!answered) result.reply.message(result.reply.message() + " (attempt " + std::to_string(result.attempts) + ")");
        if (result.attempts >= o_.max_attempts) return result;
        last_server = server;
        std::this_thread::sleep_for(backoff);
        backoff = std::min(backoff * 2, std::chrono::milliseconds(1000));
    }
}

std::vector<msg::ControlReply> Client::control(msg::ControlOp op, const std::string& model, const std::string& path,
                                               std::chrono::milliseconds timeout) {
    {
        // made on first use: in secure mode a client identity may not publish control commands at all
        std::lock_guard lock(control_mutex_);
        if (!control_requests_) {
            // both or neither: a refused reader must not leave a writer behind that the next call takes as made
            auto writer = dds_->writer<msg::ControlRequest>();
            control_replies_ = dds_->reader<msg::ControlReply>([this](const msg::ControlReply& r) {
                if (r.client_id() != o_.client_id) return;
                std::lock_guard lock(mutex_);
                if (auto it = control_pending_.find(r.request_id()); it != control_pending_.end()) it->second.push_back(r);
            });
            control_requests_ = std::move(writer);
        }
    }
    const auto until = Clock::now() + timeout;
    wait_matched(until);
    while ((control_requests_->matched() < 1 || control_replies_->matched() < 1) && Clock::now() < until)
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    msg::ControlRequest c;
    c.client_id(o_.client_id);
    c.op(op);
    c.model(model);
    c.path(path);
    size_t expected = 0;
    {
        std::lock_guard lock(mutex_);
        c.request_id(next_id_++);
        control_pending_[c.request_id()];
        for (const auto& [_, s] : servers_) expected += alive(s);
    }
    // sent again every 500 ms until every live server answered: the first copy can be lost while a
    // server's endpoints are still matching (a repeated load of the same file is harmless)
    auto next_send = Clock::now();
    for (;;) {
        if (Clock::now() >= next_send) {
            control_requests_->write(c);
            next_send = Clock::now() + std::chrono::milliseconds(500);
        }
        {
            std::lock_guard lock(mutex_);
            auto& got = control_pending_[c.request_id()];
            std::map<std::string, msg::ControlReply> by_server;
            for (const auto& r : got) by_server.emplace(r.server_id(), r);  // the first reply of each server
            if ((expected > 0 && by_server.size() >= expected) || Clock::now() >= until) {
                control_pending_.erase(c.request_id());
                std::vector<msg::ControlReply> out;
                for (auto& [_, r] : by_server) out.push_back(std::move(r));
                return out;
            }
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
}

}  // namespace lit
