// service.h - lit-server: requests from DDS (and openpi WebSocket clients) -> validation -> batcher -> the model's
// backend (backend.h: the LIT engine or TorchScript) -> one reply per request, written back the way the request came.
//
// Threads: the vendor's listener thread (and the WebSocket I/O thread) checks each request without decoding it and
// hands it to the prepare pool (bad ones are answered at once); the pool's workers decode, resize and tokenise it
// against the model version it resolved to, fairly across clients (prepare_pool.h), and queue it for a batch;
// `instances` batch workers run the engine and write each reply as soon as its batch finishes; one control thread
// loads and swaps models (commands and repository watching); one status thread. A request is answered by the
// version it was prepared with, even if that version was swapped out or unloaded meanwhile.
#pragma once

#include "batcher.h"
#include "control.h"
#include "dedup.h"
#include "http.h"
#include "metrics.h"
#include "prepare_pool.h"
#include "registry.h"
#include "stats.h"
#include "websocket.h"

#include "lit/threads.h"

#include <atomic>
#include <condition_variable>
#include <deque>
#include <set>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace lit::server {

struct ServerOptions {
    std::string server_id;  // empty: host name and process id
    wire::Options dds;
    std::string repository;  // folder of <name>.safetensors and <name>.pt files; may be empty
    std::vector<std::pair<std::string, std::string>> models;  // extra name -> checkpoint path
    std::string default_model;  // empty: the first model by name
    bool watch = false;         // reload repository files that change
    // copied (default): each checkpoint read into private memory; mapped: shared with the page cache, but a file
    // overwritten in place (cp over it, truncate) changes or crashes the server. Replace files with mv then.
    CheckpointStorage checkpoint_storage = CheckpointStorage::copied;
    ModelPrecisions precisions;  // fp32, or bf16 products (docs/performance.md), for all models and by name
    std::chrono::milliseconds watch_interval{1000};
    BatcherOptions batching;
    PreparePoolOptions preparing;  // max_waiting is batching.max_queue_size
    int engine_threads = EngineThreads::automatic;  // OpenMP threads per batch, shared by the batch workers
    wire::RequestLimits limits;  // refused on arrival with INVALID_ARGUMENT naming the bound
    DedupOptions duplicates;     // resent DDS requests answered from the first copy's result (dedup.h)
    std::string http_address = "127.0.0.1";  // /healthz, /readyz, /metrics, /v1/models (http.h)
    int http_port = 8090;                    // 0: no HTTP endpoints
    WebsocketOptions websocket;              // openpi clients (websocket.h); port 0: off
    std::chrono::milliseconds status_period{1000};
};

// reads configs/server.yaml (docs/serving.md lists the keys), then applies overrides, each KEY=VALUE with a
// dotted key (`models.default=small`) whose value is read as YAML; an empty path starts from no file. Throws
// lit::Error naming the file (or --set) and the key.
ServerOptions load_server_options(const std::string& yaml_path, const std::vector<std::string>& overrides = {});

class Server {
public:
    // loads the models (throws lit::Error when none loads), then starts serving.
    explicit Server(ServerOptions options);
    ~Server();
    // answers BUSY to new requests, finishes the queued ones, flushes replies, stops every thread.
    void shutdown();

    const std::string& id() const { return o_.server_id; }
    Registry& registry() { return registry_; }
    Stats& stats() { return stats_; }
    // the HTTP endpoints' answers, also callable directly
    std::string not_ready() const;
    std::string metrics_text();
    std::string models_json() const;

private:
    // where a request came from: its reply goes back the same way
    struct Origin {
        ReplySink reply_to;  // empty: the DDS reply topic
        wire::Guid writer;   // the DDS writer that sent it (sample info): the reply's requester, the duplicate key
    };
    struct Pending {
        msg::Request request;  // its images are dropped once prepared
        Origin from;
        std::shared_ptr<const Model> model;  // the version it resolved to on arrival
        PreparedInput prepared;
    };
    using Queue = Batcher<Pending>;

    void on_request(msg::Request r, Origin from);
    void prepare(Queue::Item&& item);
    void run_batch(std::vector<Queue::Item>&& batch);
    // one backend pass over items prepared by the same model version
    void run_pass(const Model& model, std::vector<Queue::Item*>& items, Clock::time_point start);
    // model: the model the request resolved to, when it did ("": none; the reply then names the model asked for
    // and is counted as "unknown")
    void reply_error(const msg::Request& r, const Origin& from, msg::StatusCode status, std::string message,
                     Clock::time_point arrival, const std::string& model = "");
    // counted_as: a served model's name or "unknown", never a name only a client gave
    void write_reply(msg::Reply& reply, const Origin& from, Clock::time_point arrival, const std::string& counted_as);
    // every reply's count and latency, in lit/status and /metrics (also for openpi frames refused undecoded)
    void count_reply(const std::string& model, const std::string& version, msg::StatusCode status, double ms);
    // "" or the OK reply's warning about instruction words the model does not know; logs each once per model
    std::string unknown_words_warning(const std::string& model, const std::vector<std::string>& words);
    void control_loop();
    void status_loop();
    void publish_metadata();

    ServerOptions o_;
    Registry registry_{CheckpointLimits{}, o_.checkpoint_storage, o_.precisions};
    Stats stats_;
    Metrics metrics_;
    std::atomic<size_t> in_flight_{0};
    Dedup dedup_{o_.duplicates};
    std::shared_ptr<wire::Participant> dds_;
    std::unique_ptr<wire::Writer<msg::Reply>> replies_;
    std::unique_ptr<wire::Writer<msg::Metadata>> metadata_;
    std::unique_ptr<wire::Writer<msg::ServerStatus>> status_;
    std::unique_ptr<wire::Writer<msg::ControlReply>> control_replies_;
    std::unique_ptr<EngineThreads> threads_;
    std::unique_ptr<Queue> queue_;
    std::unique_ptr<PreparePool<Queue::Item>> preparing_;
    std::unique_ptr<wire::RawReader> requests_, control_requests_;
    std::unique_ptr<HttpEndpoints> http_;
    std::unique_ptr<WebsocketServer> websocket_;

    std::atomic<bool> closed_{false};
    std::mutex mutex_;  // control queue and stop flag of the control and status threads
    std::condition_variable cv_;
    std::deque<msg::ControlRequest> commands_;
    std::mutex warned_mutex_;
    std::set<std::pair<std::string, std::string>> warned_words_;  // (model, word) already logged as unknown
    bool stopping_ = false;
    std::thread control_thread_, status_thread_;
    Controller controller_{registry_, o_.repository, o_.watch};  // control thread only (after start-up)
    std::once_flag shutdown_once_;
};

}  // namespace lit::server
