// lit/client.h - talk to lit-server replicas over DDS (either vendor).
//
//   lit::ClientOptions options;
//   options.dds.vendor = lit::wire::Vendor::cyclone;
//   lit::Client client(options);
//   if (!client.wait_for_server(std::chrono::seconds(5))) ...;
//   if (auto problem = client.check(obs); !problem.empty()) ...;      // against the server's metadata
//   lit::InferResult r = client.infer(obs);                              // blocking, retries on timeout/BUSY
//   std::future<lit::InferResult> f = client.infer_async(obs);
//
// Each attempt goes to one replica: the one with the shortest queue in its last status, counting what this
// client already has in flight there, and not one that timed out since its last status. A retry after a timeout
// or BUSY backs off and prefers another replica.
#pragma once

#include "lit/error.h"
#include "lit/observation.h"
#include "lit/wire.h"

#include <chrono>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace lit {

struct ClientOptions {
    wire::Options dds;
    // share one participant between the clients of a process (cheaper than one each); null: create one.
    std::shared_ptr<wire::Participant> participant;
    std::string client_id;  // empty: host, process id and a counter
    std::string model;      // model of every request; empty: the server's default
    std::chrono::milliseconds timeout{2000};  // per attempt; also the request's deadline at the server
    int max_attempts = 4;
    std::chrono::milliseconds backoff{20};  // before the second attempt; doubles, at most 1 s
    // requests of this client waiting for a reply, at most; an attempt past it is not sent and fails at once
    // (BUSY, "not sent: ..."). At most the request topic's history depth (256, configs/qos/): a reliable reader
    // gets a writer's samples in order, so the server can lack a request only while every later one is
    // unanswered too, and with fewer than 256 waiting none leaves the writer's history before it is delivered.
    int max_in_flight = 128;
};

// an observation as a request's images, state, instruction and seed (the bytes are copied); no ids, no model.
msg::Request to_request(const Observation& obs);

// every request ends in one: the server's reply, or one made here with an empty server_id saying why none came:
// DEADLINE_EXCEEDED (no reply within the timeout, or no live server) or BUSY ("not sent": max_in_flight reached,
// or the DDS writer refused it).
struct InferResult {
    msg::Reply reply;  // the last attempt's reply
    int attempts = 0;
    double latency_ms = 0;  // send to reply of the last attempt, as the client saw it
    bool ok() const { return reply.status() == msg::OK; }
};

class Client {
public:
    explicit Client(ClientOptions options);
    ~Client();
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

    // waits until n_servers servers published metadata and the request and reply endpoints matched them.
    bool wait_for_server(std::chrono::milliseconds timeout, size_t n_servers = 1);
    std::vector<std::string> servers() const;
    std::optional<msg::ServerStatus> status(const std::string& server_id) const;
    // the model's metadata from any live server ("" = the default model).
    std::optional<msg::ModelInfo> model_info(const std::string& model = "") const;
    // the problem with obs for that model, or empty; also says when no server has announced the model.
    std::string check(const Observation& obs) const;

    InferResult infer(const Observation& obs);
    // encodes obs at once (its image bytes may go away after the call), then sends in the background.
    std::future<InferResult> infer_async(const Observation& obs);

    // sends a control command and collects the replies of every live server until timeout. The control
    // endpoints are made on the first call; throws std::runtime_error where the DDS permissions refuse them.
    std::vector<msg::ControlReply> control(msg::ControlOp op, const std::string& model, const std::string& path,
                                           std::chrono::milliseconds timeout);

    const std::string& id() const { return o_.client_id; }
    const ClientOptions& options() const { return o_; }

private:
    struct Server {
        msg::Metadata metadata;
        std::optional<msg::ServerStatus> status;
        std::chrono::steady_clock::time_point seen;
        int in_flight = 0;
        // an attempt to it timed out since its last status: chosen only when no other is, so a killed replica is
        // left at its first timeout, not only once its status is 3 s old
        bool timed_out = false;
    };
    msg::Request encode(const Observation& obs) const;
    InferResult send(msg::Request request);
    msg::Reply attempt(msg::Request& request, const std::string& server, std::chrono::steady_clock::time_point until);
    msg::Reply local_reply(msg::StatusCode status, std::string message) const;
    std::string pick_server(const std::string& avoid);
    bool wait_matched(std::chrono::steady_clock::time_point until) const;
    bool ping(const std::string& server_id, std::chrono::steady_clock::time_point until);
    void on_reply(const msg::Reply& r);
    void on_metadata(const msg::Metadata& m);
    void on_status(const msg::ServerStatus& s);
    bool alive(const Server& s) const;

    ClientOptions o_;
    std::shared_ptr<wire::Participant> dds_;
    std::unique_ptr<wire::Writer<msg::Request>> requests_;
    wire::Guid request_writer_;  // requests_'s GUID: the requester our replies name
    std::mutex control_mutex_;  // guards making the control endpoints
    std::unique_ptr<wire::Writer<msg::ControlRequest>> control_requests_;

    mutable std::mutex mutex_;
    std::map<std::string, Server> servers_;
    std::map<uint64_t, std::promise<msg::Reply>> pending_;
    std::map<uint64_t, std::vector<msg::ControlReply>> control_pending_;
    uint64_t next_id_ = 1;
    size_t round_robin_ = 0;

    // readers last: destroyed first, so no callback runs into a half-destroyed client
    std::unique_ptr<wire::RawReader> replies_, metadata_, status_, control_replies_;
};

}  // namespace lit
