// lit/msg.h - the C++ mapping of idl/lit.idl: the samples every lit client and lit-server deal in.
//
// Vendor-free: nothing here includes Fast DDS or Cyclone DDS, so a client built with one vendor needs nothing
// of the other. Each adapter maps these classes to its vendor's encoding of the same IDL (XCDR1, @final):
// the Fast DDS adapter serializes them through Fast CDR field by field in fields() order (fastdds_types.cpp),
// the Cyclone adapter converts them to idlc's C structs (cyclone_transport.cpp). The cross-vendor tests check
// both against each other on the wire.
//
// Accessors follow the IDL's C++ mapping as fastddsgen writes it: r.seed() reads, r.seed(7) sets, and on a
// non-const sample r.images() is a reference to change in place. Every field starts zero or empty.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

// one IDL field: its storage and its three accessors.
#define LIT_MSG_FIELD(Type, name)                       \
public:                                                 \
    const Type& name() const { return name##_; }        \
    Type& name() { return name##_; }                    \
    void name(Type v) { name##_ = std::move(v); }       \
                                                        \
private:                                                \
    Type name##_{};

// the fields in IDL order, the order they travel in (the adapters' serializers walk them).
#define LIT_MSG_FIELDS(...)                                     \
public:                                                         \
    auto fields() const { return std::tie(__VA_ARGS__); }       \
    auto fields() { return std::tie(__VA_ARGS__); }

// the @key fields in IDL order: samples with other values are other instances, each kept by a keep-last reader
#define LIT_MSG_KEY(...)                                        \
public:                                                         \
    auto key() const { return std::tie(__VA_ARGS__); }

namespace lit::msg {

// an RTPS GUID as both vendors carry it: a 12-byte participant prefix, then a 4-byte entity id. Names one writer.
using Guid = std::array<uint8_t, 16>;

// enums travel as 4-byte unsigned values (XCDR1).
enum Encoding : uint32_t { RAW_RGB8, JPEG, PNG };
enum StatusCode : uint32_t { OK, INVALID_ARGUMENT, UNKNOWN_MODEL, BUSY, DEADLINE_EXCEEDED, INTERNAL };
enum ControlOp : uint32_t { LIST, LOAD, UNLOAD };

class Image {
    LIT_MSG_FIELD(std::string, camera)
    LIT_MSG_FIELD(Encoding, encoding)
    LIT_MSG_FIELD(uint32_t, width)  // required for RAW_RGB8; 0 = any for JPEG/PNG
    LIT_MSG_FIELD(uint32_t, height)
    LIT_MSG_FIELD(std::vector<uint8_t>, data)
    LIT_MSG_FIELDS(camera_, encoding_, width_, height_, data_)
};

// a Request with no images, no state and no instruction is a handshake ping (lit.idl).
class Request {
    LIT_MSG_FIELD(std::string, client_id)  // names the client; replies are matched on (requester, client_id, request_id)
    LIT_MSG_FIELD(uint64_t, request_id)
    LIT_MSG_FIELD(std::string, server_id)  // the replica that should answer; empty = every server answers
    LIT_MSG_FIELD(std::string, model)      // empty = the server's default model
    LIT_MSG_FIELD(std::vector<Image>, images)
    LIT_MSG_FIELD(std::vector<float>, state)
    LIT_MSG_FIELD(std::string, instruction)
    LIT_MSG_FIELD(int64_t, deadline_ns)  // absolute, system clock, ns since the epoch; 0 = none
    LIT_MSG_FIELD(uint64_t, seed)        // flow-matching noise seed; same seed, same chunk
    LIT_MSG_FIELDS(client_id_, request_id_, server_id_, model_, images_, state_, instruction_, deadline_ns_, seed_)
};

class TimingBreakdown {
    LIT_MSG_FIELD(double, queue_ms)  // arrival to batch start
    LIT_MSG_FIELD(double, preprocess_ms)
    LIT_MSG_FIELD(double, inference_ms)  // the whole batch's forward pass
    LIT_MSG_FIELD(uint32_t, batch_size)  // 0: not computed (a resent request answered from its first reply, or an error)
    LIT_MSG_FIELDS(queue_ms_, preprocess_ms_, inference_ms_, batch_size_)
};

class Reply {
    LIT_MSG_FIELD(std::string, client_id)
    LIT_MSG_FIELD(uint64_t, request_id)
    LIT_MSG_FIELD(std::string, server_id)
    LIT_MSG_FIELD(StatusCode, status)
    LIT_MSG_FIELD(std::string, message)  // names the problem when status != OK; on OK, a warning or empty
    LIT_MSG_FIELD(std::string, model)
    LIT_MSG_FIELD(std::string, version)  // content hash of the checkpoint that answered
    LIT_MSG_FIELD(uint32_t, horizon)
    LIT_MSG_FIELD(uint32_t, action_dim)
    LIT_MSG_FIELD(std::vector<float>, actions)    // (horizon, action_dim) row-major
    LIT_MSG_FIELD(std::vector<float>, goal_pose)  // predicted terminal pose, empty without a pose decoder
    LIT_MSG_FIELD(TimingBreakdown, timings)
    LIT_MSG_FIELD(Guid, requester)  // the DDS writer of the request (the server's sample info); zero over WebSocket
    LIT_MSG_FIELDS(client_id_, request_id_, server_id_, status_, message_, model_, version_, horizon_, action_dim_,
                   actions_, goal_pose_, timings_, requester_)
};

class ModelInfo {
    LIT_MSG_FIELD(std::string, name)
    LIT_MSG_FIELD(std::string, version)
    LIT_MSG_FIELD(std::vector<std::string>, cameras)
    LIT_MSG_FIELD(uint32_t, image_size)
    LIT_MSG_FIELD(uint32_t, state_dim)
    LIT_MSG_FIELD(uint32_t, action_dim)
    LIT_MSG_FIELD(uint32_t, horizon)
    LIT_MSG_FIELDS(name_, version_, cameras_, image_size_, state_dim_, action_dim_, horizon_)
};

class Metadata {
    LIT_MSG_FIELD(std::string, server_id)
    LIT_MSG_FIELD(std::string, default_model)
    LIT_MSG_FIELD(std::vector<ModelInfo>, models)
    LIT_MSG_FIELDS(server_id_, default_model_, models_)
    LIT_MSG_KEY(server_id_)  // one instance per server
};

class ServerStatus {
    LIT_MSG_FIELD(std::string, server_id)
    LIT_MSG_FIELD(uint64_t, stamp_ns)
    LIT_MSG_FIELD(uint32_t, queue_depth)
    LIT_MSG_FIELD(uint32_t, max_queue_size)
    LIT_MSG_FIELD(double, mean_batch_size)  // over the last period
    LIT_MSG_FIELD(double, p50_ms)           // request latency, arrival to reply written, last period
    LIT_MSG_FIELD(double, p90_ms)
    LIT_MSG_FIELD(double, p99_ms)
    LIT_MSG_FIELD(std::vector<uint64_t>, counts)  // replies by StatusCode since start, indexed by the enum value
    LIT_MSG_FIELD(std::vector<ModelInfo>, models)
    LIT_MSG_FIELDS(server_id_, stamp_ns_, queue_depth_, max_queue_size_, mean_batch_size_, p50_ms_, p90_ms_, p99_ms_,
                   counts_, models_)
};

class ControlRequest {
    LIT_MSG_FIELD(std::string, client_id)
    LIT_MSG_FIELD(uint64_t, request_id)
    LIT_MSG_FIELD(ControlOp, op)
    LIT_MSG_FIELD(std::string, model)
    LIT_MSG_FIELD(std::string, path)  // LOAD: checkpoint file; empty = reload the model's current file
    LIT_MSG_FIELDS(client_id_, request_id_, op_, model_, path_)
};

class ControlReply {
    LIT_MSG_FIELD(std::string, client_id)
    LIT_MSG_FIELD(uint64_t, request_id)
    LIT_MSG_FIELD(std::string, server_id)
    LIT_MSG_FIELD(StatusCode, status)
    LIT_MSG_FIELD(std::string, message)
    LIT_MSG_FIELD(std::vector<ModelInfo>, models)
    LIT_MSG_FIELDS(client_id_, request_id_, server_id_, status_, message_, models_)
};

// the name each type is registered under on the wire (both vendors: the IDL's scoped name).
template <class T> constexpr const char* type_name = nullptr;
template <> inline constexpr const char* type_name<Request> = "lit::msg::Request";
template <> inline constexpr const char* type_name<Reply> = "lit::msg::Reply";
template <> inline constexpr const char* type_name<ControlRequest> = "lit::msg::ControlRequest";
template <> inline constexpr const char* type_name<ControlReply> = "lit::msg::ControlReply";
template <> inline constexpr const char* type_name<Metadata> = "lit::msg::Metadata";
template <> inline constexpr const char* type_name<ServerStatus> = "lit::msg::ServerStatus";

}  // namespace lit::msg

#undef LIT_MSG_FIELD
#undef LIT_MSG_FIELDS
#undef LIT_MSG_KEY
