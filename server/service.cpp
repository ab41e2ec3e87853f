// service.cpp - the request path, control and status of lit-server.
#include "service.h"

#include "request.h"

#include "lit/quote.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cmath>

namespace lit::server {

namespace {

double ms_between(Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
}

msg::StatusCode code_of(Status s) {
    return s == Status::ok ? msg::OK : s == Status::invalid_argument ? msg::INVALID_ARGUMENT : msg::INTERNAL;
}

std::string default_server_id() {
    char host[256] = {};
    gethostname(host, sizeof host - 1);
    return std::string(host) + "-" + std::to_string(getpid());
}

// "" when every number of the chunk is finite; else which one is not, for the INTERNAL reply that replaces it
std::string non_finite_value(const ActionChunk& c) {
    for (const auto& [what, values] : {std::pair{"actions", &c.actions}, std::pair{"goal_pose", &c.goal_pose}})
        for (size_t i = 0; i < values->size(); ++i)
            if (!std::isfinite((*values)[i]))
                return std::string(what) + "[" + std::to_string(i) + "] = " + std::to_string((*values)[i]);
    return "";
}

std::string joined(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
    return s.empty() ? "none" : s;
}

}  // namespace

Server::Server(ServerOptions options) : o_(std::move(options)) {
    if (o_.server_id.empty()) o_.server_id = default_server_id();
    registry_.observe([this](const std::string& name, Registry::Event e, const std::string& version) {
        switch (e) {
            case Registry::Event::loaded: return metrics_.loaded(name, version, false);
            case Registry::Event::swapped: return metrics_.loaded(name, version, true);
            case Registry::Event::refused: return metrics_.load_failed(name);
            case Registry::Event::unloaded: return metrics_.unloaded(name);
        }
    });
    controller_.load_repository();
    for (const auto& [name, path] : o_.models) registry_.load(name, path);  // a named checkpoint must load
    registry_.set_default(o_.default_model);
    if (registry_.list().empty()) throw Error("no model to serve (repository '" + o_.repository + "', no --model)");
    if (!o_.default_model.empty() && !registry_.get(o_.default_model))
        throw Error("default model '" + o_.default_model + "' is not loaded");
    for (const auto& m : registry_.list())
        spdlog::info("serving {} version {} ({}) from {}", m->name, m->version, m->backend->kind(), m->path);
    threads_ = std::make_unique<EngineThreads>(o_.engine_threads);
    spdlog::info("{}", threads_->describe());

    dds_ = wire::Participant::create(o_.dds);
    replies_ = dds_->writer<msg::Reply>();
    metadata_ = dds_->writer<msg::Metadata>();
    status_ = dds_->writer<msg::ServerStatus>();
    control_replies_ = dds_->writer<msg::ControlReply>();
    queue_ = std::make_unique<Queue>(
        o_.batching, [this](std::vector<Queue::Item>&& b) { run_batch(std::move(b)); },
        [this](Queue::Item&& i) {
            reply_error(i.job.request, i.job.from, msg::DEADLINE_EXCEEDED,
                        "deadline passed after " + std::to_string(ms_between(i.arrival, Clock::now())) +
                            " ms in the queue",
                        i.arrival, i.model);
        });
    PreparePoolOptions preparing = o_.preparing;
    preparing.max_waiting = o_.batching.max_queue_size;
    preparing_ = std::make_unique<PreparePool<Queue::Item>>(preparing, [this](Queue::Item&& i) { prepare(std::move(i)); });
    // the ports first: a server refused one stops here, before it says it is ready, with no thread started
    if (o_.http_port > 0) {
        http_ = std::make_unique<HttpEndpoints>(
            o_.http_address, o_.http_port,
            HttpHandlers{[this] { return not_ready(); }, [this] { return metrics_text(); }, [this] { return models_json(); }});
        spdlog::info("http: /healthz /readyz /metrics /v1/models on {}:{}", o_.http_address, o_.http_port);
    }
    if (o_.websocket.port > 0) {
        WebsocketHandlers h;
        h.server_id = o_.server_id;
        h.resolve = [this](const std::string& name) -> std::optional<msg::ModelInfo> {
            const auto m = registry_.get(name);
            return m ? std::optional(m->info) : std::nullopt;
        };
        h.submit = [this](msg::Request&& r, ReplySink reply_to) { on_request(std::move(r), {std::move(reply_to), {}}); };
        h.refused = [this](const std::string& model, double seconds) { count_reply(model, "", msg::INVALID_ARGUMENT, seconds * 1e3); };
        websocket_ = std::make_unique<WebsocketServer>(o_.websocket, std::move(h));
        spdlog::info("openpi WebSocket front end on ws://{}:{}/[model]{}", o_.websocket.address, o_.websocket.port,
                     o_.websocket.api_key.empty() ? "" : " (API key required)");
    }
    publish_metadata();
    // readers next: their callbacks may run at once, and only queue commands for the control thread
    control_requests_ = dds_->reader<msg::ControlRequest>([this](const msg::ControlRequest& c) {
        std::lock_guard lock(mutex_);
        commands_.push_back(c);
        cv_.notify_all();
    });
    requests_ = dds_->reader<msg::Request>([this](const msg::Request& r, const wire::Guid& writer) { on_request(r, {{}, writer}); });
    // threads last: nothing after them throws, so a refused start never destroys a joinable thread (std::terminate)
    control_thread_ = std::thread([this] { control_loop(); });
    status_thread_ = std::thread([this] { status_loop(); });
    spdlog::info("{} ready on {} domain {}: max_batch_size {}, max_queue_delay {} us, max_queue_size {}, {} preparing "
                 "threads, {} waiting per client", o_.server_id, wire::to_string(o_.dds.vendor), o_.dds.domain,
                 o_.batching.max_batch_size, o_.batching.max_queue_delay.count(), o_.batching.max_queue_size,
                 o_.preparing.threads, o_.preparing.max_per_client);
}

Server::~Server() { shutdown(); }

void Server::shutdown() {
    std::call_once(shutdown_once_, [this] {
        spdlog::info("{} shutting down: finishing {} queued requests", o_.server_id, preparing_->depth() + queue_->depth());
        closed_ = true;
        preparing_->drain();  // every waiting request prepared and queued (or answered) first
        queue_->drain();
        {
            std::lock_guard lock(mutex_);
            stopping_ = true;
        }
        cv_.notify_all();
        control_thread_.join();
        status_thread_.join();
        requests_.reset();
        control_requests_.reset();
        replies_->flush(1000);
        control_replies_->flush(1000);
        websocket_.reset();  // after the drain: every queued reply has been handed to its connection
        http_.reset();  // /readyz said "draining" until here
        const auto c = stats_.counts();
        spdlog::info("{} stopped: {} OK, {} errors", o_.server_id, c[msg::OK],
                     c[msg::INVALID_ARGUMENT] + c[msg::UNKNOWN_MODEL] + c[msg::BUSY] + c[msg::DEADLINE_EXCEEDED] +
                         c[msg::INTERNAL]);
    });
}

// listener (or WebSocket I/O) thread: cheap checks only, then queue. Never blocks.
void Server::on_request(msg::Request r, Origin from) {
    const auto arrival = Clock::now();
    if (addressed_elsewhere(r, o_.server_id)) return;
    // before anything of the request is kept (duplicate memory, labels) or echoed
    if (auto problem = wire::check_strings(r, o_.limits); !problem.empty())
        return reply_error(r, from, msg::INVALID_ARGUMENT, std::move(problem), arrival);
    if (!from.reply_to && is_ping(r)) {  // a DDS handshake (openpi frames without inputs are refused when decoded)
        msg::Reply ping;
        ping.client_id(r.client_id());
        ping.request_id(r.request_id());
        ping.requester(from.writer);
        ping.server_id(o_.server_id);
        ping.status(msg::OK);
        replies_->write(ping);
        return;
    }
    if (!from.reply_to) {  // DDS: a resend of (writer, client_id, request_id) is never computed twice (dedup.h)
        msg::Reply stored;
        switch (dedup_.admit(from.writer, r.client_id(), r.request_id(), &stored)) {
        case Dedup::Seen::fresh: break;
        case Dedup::Seen::in_flight: metrics_.duplicate(false); return;  // the first copy's reply answers it
        case Dedup::Seen::answered:
            metrics_.duplicate(true);
            stored.timings(msg::TimingBreakdown{});  // zero: not computed again (batch_size 0 says so)
            return write_reply(stored, from, arrival, stored.model());
        }
    }
    const auto model = registry_.get(r.model());
    if (closed_) return reply_error(r, from, msg::BUSY, "server is shutting down", arrival, model ? model->name : "");
    if (!model)
        return reply_error(r, from, msg::UNKNOWN_MODEL,
                           "unknown model " + quote(r.model()) + " (serving: " + joined(registry_.names()) + ")", arrival);
    auto deadline = Clock::time_point::max();
    if (r.deadline_ns() != 0) {
        const int64_t left_ns = r.deadline_ns() - wire::now_ns();
        if (left_ns <= 0)
            return reply_error(r, from, msg::DEADLINE_EXCEEDED,
                               "deadline passed " + std::to_string(double(-left_ns) / 1e6) + " ms before arrival",
                               arrival, model->name);
        deadline = arrival + std::chrono::nanoseconds(left_ns);
    }
    if (auto problem = wire::check_request(model->info, r, o_.limits); !problem.empty())
        return reply_error(r, from, msg::INVALID_ARGUMENT, std::move(problem), arrival, model->name);
    const std::string client = r.client_id();
    Queue::Item item{model->name, arrival, deadline, {std::move(r), std::move(from), model, {}}};
    if (!preparing_->submit(client, item))  // refused: the item is left as it was
        reply_error(item.job.request, item.job.from, msg::BUSY,
                    closed_ ? "server is shutting down"
                            : "queue full (at most " + std::to_string(o_.preparing.max_per_client) + " requests of a client and " +
                                  std::to_string(o_.batching.max_queue_size) + " in all wait to be prepared)",
                    arrival, model->name);
}

// prepare pool worker: the request's own work (decoding, resizing, tokenising), then into the batch queue.
void Server::prepare(Queue::Item&& item) {
    Pending& p = item.job;
    if (Clock::now() >= item.deadline)
        return reply_error(p.request, p.from, msg::DEADLINE_EXCEEDED,
                           "deadline passed after " + std::to_string(ms_between(item.arrival, Clock::now())) +
                               " ms waiting to be prepared",
                           item.arrival, item.model);
    p.prepared = p.model->backend->prepare(observation_of(p.request));
    p.request.images().clear();  // decoded into the prepared input: the bytes can go
    if (!p.prepared.ok())
        return reply_error(p.request, p.from, code_of(p.prepared.result.status), std::move(p.prepared.result.error),
                           item.arrival, item.model);
    if (!queue_->submit(item))  // refused: the item is left as it was
        reply_error(p.request, p.from, msg::BUSY,
                    closed_ ? "server is shutting down"
                            : "queue full (" + std::to_string(o_.batching.max_queue_size) + " requests wait for a batch)",
                    item.arrival, item.model);
}

// batch worker: one backend pass per model version among the batch (a swap between arrivals makes two).
void Server::run_batch(std::vector<Queue::Item>&& batch) {
    const auto start = Clock::now();
    in_flight_ += batch.size();
    struct Leave {
        std::atomic<size_t>& n;
        size_t k;
        ~Leave() { n -= k; }
    } leave{in_flight_, batch.size()};
    std::vector<bool> done(batch.size(), false);
    for (size_t first = 0; first < batch.size(); ++first) {
        if (done[first]) continue;
        const Model& model = *batch[first].job.model;
        std::vector<Queue::Item*> items;
        for (size_t k = first; k < batch.size(); ++k)
            if (!done[k] && batch[k].job.model.get() == &model) items.push_back(&batch[k]), done[k] = true;
        run_pass(model, items, start);
    }
}

void Server::run_pass(const Model& model, std::vector<Queue::Item*>& items, Clock::time_point start) {
    std::vector<PreparedInput> prepared;
    prepared.reserve(items.size());
    for (auto* i : items) prepared.push_back(std::move(i->job.prepared));
    std::vector<ActionChunk> results;
    const int threads = threads_->apply(o_.batching.instances);
    try {
        results = model.backend->infer(std::span(prepared), threads);
    } catch (const std::exception& e) {
        for (auto* i : items)
            reply_error(i->job.request, i->job.from, msg::INTERNAL, std::string("inference failed: ") + e.what(),
                        i->arrival, i->model);
        return;
    }
    stats_.record_batch(items.size());
    metrics_.batch(model.name, items.size());
    for (size_t k = 0; k < items.size(); ++k) {
        const Queue::Item& item = *items[k];
        const msg::Request& rq = item.job.request;
        ActionChunk& res = results[k];
        // a robot that trusts OK would execute it: this request alone is answered INTERNAL, its batch goes on
        if (const std::string bad = res.ok() ? non_finite_value(res) : ""; !bad.empty()) {
            metrics_.non_finite(model.name);
            spdlog::error("model {} version {}: non-finite chunk for {}/{} ({}), answered INTERNAL", model.name,
                          model.version, quote(rq.client_id()), rq.request_id(), bad);
            reply_error(rq, item.job.from, msg::INTERNAL,
                        "the model computed a non-finite chunk (" + bad + "); not sent as OK", item.arrival, model.name);
            continue;
        }
        msg::Reply r;
        r.client_id(rq.client_id());
        r.request_id(rq.request_id());
        r.status(code_of(res.status));
        r.message(res.ok() ? unknown_words_warning(model.name, res.unknown_words) : std::move(res.error));
        r.model(model.name);
        r.version(model.version);
        r.horizon(uint32_t(res.horizon));
        r.action_dim(uint32_t(res.action_dim));
        r.actions(std::move(res.actions));
        r.goal_pose(std::move(res.goal_pose));
        // waiting (to be prepared, then for a batch) = arrival -> batch start, less the preparation itself
        r.timings().queue_ms(std::max(0.0, ms_between(item.arrival, start) - res.preprocess_ms));
        r.timings().preprocess_ms(res.preprocess_ms);
        r.timings().inference_ms(res.inference_ms);
        r.timings().batch_size(uint32_t(items.size()));
        metrics_.computed(model.name, r.timings().queue_ms() / 1e3, res.preprocess_ms / 1e3, res.inference_ms / 1e3);
        write_reply(r, item.job.from, item.arrival, model.name);
    }
}

std::string Server::unknown_words_warning(const std::string& model, const std::vector<std::string>& words) {
    if (words.empty()) return "";
    std::string list;
    for (const auto& w : words) list += (list.empty() ? "" : ", ") + quote(w);
    {
        std::lock_guard lock(warned_mutex_);
        for (const auto& w : words)
            if (warned_words_.emplace(model, w).second)
                spdlog::warn("model {}: instruction word {} is not in its vocabulary; read as <unk> (said once per word)",
                             model, quote(w));
    }
    return std::to_string(words.size()) + " instruction word" + (words.size() == 1 ? "" : "s") +
           " not in the model's vocabulary, read as <unk>: " + list;
}

void Server::reply_error(const msg::Request& rq, const Origin& from, msg::StatusCode status, std::string message,
                         Clock::time_point arrival, const std::string& model) {
    // a name over its bound is not echoed to every reader of the reply topic (the reply still names its requester)
    const auto echoed = [this](const std::string& name) { return name.size() <= o_.limits.max_name_bytes ? name : ""; };
    msg::Reply r;
    r.client_id(echoed(rq.client_id()));
    r.request_id(rq.request_id());
    r.status(status);
    r.message(std::move(message));
    r.model(!model.empty() ? model : echoed(rq.model()));
    spdlog::debug("{} {}/{}: {}", wire::to_string(status), quote(rq.client_id()), rq.request_id(), r.message());
    write_reply(r, from, arrival, model.empty() ? "unknown" : model);
}

void Server::write_reply(msg::Reply& r, const Origin& from, Clock::time_point arrival, const std::string& counted_as) {
    r.server_id(o_.server_id);
    r.requester(from.writer);
    if (from.reply_to) from.reply_to(r);
    else {
        dedup_.replied(r);  // before the write: a resend arriving after it finds the reply
        replies_->write(r);
    }
    count_reply(counted_as, r.version(), r.status(), ms_between(arrival, Clock::now()));
}

void Server::count_reply(const std::string& model, const std::string& version, msg::StatusCode status, double ms) {
    stats_.record_reply(status, ms);
    metrics_.reply(model, version, status, ms / 1e3);
}

std::string Server::not_ready() const {
    if (closed_) return "draining: new requests are answered BUSY while the queued ones finish";
    if (registry_.list().empty()) return "no model loaded";
    return "";
}

std::string Server::metrics_text() {
    return metrics_.scrape(preparing_->depth() + queue_->depth(), in_flight_, size_t(replies_->matched()));
}

std::string Server::models_json() const {
    nlohmann::json models = nlohmann::json::array();
    const std::string default_name = registry_.default_name();
    for (const auto& m : registry_.list()) {
        const auto& i = m->info;
        models.push_back({{"name", m->name},
                          {"version", m->version},
                          {"path", m->path},
                          {"loaded_at_unix_s", std::chrono::duration<double>(m->loaded_at.time_since_epoch()).count()},
                          {"default", m->name == default_name},
                          {"backend", m->backend->kind()},
                          {"cameras", i.cameras()},
                          {"image_size", i.image_size()},
                          {"state_dim", i.state_dim()},
                          {"action_dim", i.action_dim()},
                          {"horizon", i.horizon()}});
    }
    return nlohmann::json{{"server_id", o_.server_id}, {"models", models}}.dump(2) + "\n";
}

void Server::publish_metadata() {
    msg::Metadata m;
    m.server_id(o_.server_id);
    m.default_model(registry_.default_name());
    m.models(registry_.infos());
    metadata_->write(m);
}

// model changes are serialised here, off the request path: commands first, then the repository watch.
void Server::control_loop() {
    std::unique_lock lock(mutex_);
    for (;;) {
        const auto wait = controller_.watching() ? o_.watch_interval : std::chrono::milliseconds(3600000);
        cv_.wait_for(lock, wait, [this] { return stopping_ || !commands_.empty(); });
        if (stopping_) return;
        std::deque<msg::ControlRequest> todo;
        todo.swap(commands_);
        lock.unlock();
        bool changed_any = false;
        for (const auto& c : todo) {
            bool changed = false;
            msg::ControlReply r = controller_.run(c, changed);
            r.server_id(o_.server_id);
            control_replies_->write(r);
            changed_any |= changed;
        }
        changed_any |= controller_.watch();
        if (changed_any) publish_metadata();
        lock.lock();
    }
}

void Server::status_loop() {
    std::unique_lock lock(mutex_);
    while (!cv_.wait_for(lock, o_.status_period, [this] { return stopping_; })) {
        lock.unlock();
        msg::ServerStatus s;
        s.server_id(o_.server_id);
        s.stamp_ns(uint64_t(wire::now_ns()));
        s.queue_depth(uint32_t(preparing_->depth() + queue_->depth()));
        s.max_queue_size(uint32_t(o_.batching.max_queue_size));
        stats_.publish_into(s);
        s.models(registry_.infos());
        status_->write(s);
        if (s.mean_batch_size() > 0)
            spdlog::info("queue {} | batch {:.2f} | p50 {:.2f} p90 {:.2f} p99 {:.2f} ms | ok {}", s.queue_depth(),
                         s.mean_batch_size(), s.p50_ms(), s.p90_ms(), s.p99_ms(), s.counts()[msg::OK]);
        lock.lock();
    }
}

}  // namespace lit::server
