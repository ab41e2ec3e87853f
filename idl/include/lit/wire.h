// lit/wire.h - the transport between lit clients and lit-server, on Fast DDS or Cyclone DDS.
//
//   auto dds = lit::wire::Participant::create({.vendor = lit::wire::Vendor::cyclone, .domain = 7});
//   auto requests = dds->writer<lit::msg::Request>();
//   auto replies = dds->reader<lit::msg::Reply>([](const lit::msg::Reply& r) { ... });
//   auto requests = dds->reader<lit::msg::Request>([](const lit::msg::Request& r, const lit::wire::Guid& writer) { ... });
//
// Samples are the IDL's C++ mapping (lit/msg.h, lit::msg::*), whichever vendor carries them. Each type travels
// on exactly one topic with one QoS (configs/qos/), so the type alone picks both. Callbacks run on the vendor's
// listener thread: keep them short and never block in them. A build has one or both vendors (LIT_WITH_FASTDDS,
// LIT_WITH_CYCLONE); asking for one it lacks is an error that says so.
#pragma once

#include "lit/msg.h"

#include <functional>
#include <memory>
#include <string>

namespace lit::wire {

enum class Vendor { fastdds, cyclone };
using msg::Guid;
Vendor parse_vendor(const std::string& name);  // "fastdds" | "cyclone"; throws std::invalid_argument
std::string to_string(Vendor v);
bool vendor_built(Vendor v);  // whether this build has the vendor's adapter
Vendor default_vendor();      // Fast DDS where built, else Cyclone: every tool's default

struct Options {
    Vendor vendor = default_vendor();
    int domain = 0;
    // each vendor reads its own; empty: that vendor's defaults (Cyclone then honours CYCLONEDDS_URI).
    std::string fastdds_profiles;  // XML profiles: participant "lit_participant", "<topic>_writer"/"_reader"
    std::string cyclone_config;    // a Cyclone config file or inline XML
    // DDS Security: a keystore enclave of scripts/make_keystore.sh (docs/serving.md); empty: security off.
    std::string security_enclave{};
};

// Fast DDS logs (routed to spdlog) are written by a thread of its own: this waits until what was logged is out.
void flush_vendor_logs();

// a shipped file named relative to the repository root (configs/qos/fastdds_loopback.xml), found from any working
// directory: as given when it exists there (or is absolute), else under $LIT_SHARE_DIR, else under the source tree
// the tools were built from; as given when none has it (the error then names it).
std::string resolve_shipped_path(const std::string& path);

// the files of an enclave as the file: URIs both vendors' builtin plugins take.
struct EnclaveFiles {
    std::string identity_ca, certificate, private_key, permissions_ca, governance, permissions;
};
// throws std::runtime_error naming the first missing file.
EnclaveFiles enclave_files(const std::string& enclave);

// the topics, in the ROS 2 service naming convention.
enum class Topic { policy_request, policy_reply, control_request, control_reply, metadata, status };
const char* topic_name(Topic t);

// the QoS of each topic. Fast DDS reads it from the XML profiles (which must agree), Cyclone from here.
struct TopicQos {
    bool reliable;
    bool transient_local;  // metadata: late joiners get the last sample of every server
    int depth;             // keep-last history depth, per instance
    int instances = 1;     // keyed topics: instances a reader keeps (metadata: one per server)
};
TopicQos topic_qos(Topic t);

template <class T> struct topic_of;
template <> struct topic_of<msg::Request> { static constexpr Topic value = Topic::policy_request; };
template <> struct topic_of<msg::Reply> { static constexpr Topic value = Topic::policy_reply; };
template <> struct topic_of<msg::ControlRequest> { static constexpr Topic value = Topic::control_request; };
template <> struct topic_of<msg::ControlReply> { static constexpr Topic value = Topic::control_reply; };
template <> struct topic_of<msg::Metadata> { static constexpr Topic value = Topic::metadata; };
template <> struct topic_of<msg::ServerStatus> { static constexpr Topic value = Topic::status; };

// type-erased endpoints: the adapters deal in void* samples of the topic's type.
class RawWriter {
public:
    virtual ~RawWriter() = default;
    virtual bool write(const void* sample) = 0;  // false: refused (a reliable history full past its blocking time)
    virtual int matched() const = 0;  // matched readers
    virtual Guid guid() const = 0;    // this writer's, as every reader sees it in its sample info
    // waits until every matched reliable reader acknowledged what was written (before a clean exit).
    virtual void flush(int timeout_ms) = 0;
};
class RawReader {
public:
    virtual ~RawReader() = default;
    virtual int matched() const = 0;  // matched writers
};
// writer: the GUID of the DataWriter that wrote the sample, from the vendor's sample info
using RawCallback = std::function<void(const void* sample, const Guid& writer)>;

template <class T> class Writer {
public:
    explicit Writer(std::unique_ptr<RawWriter> raw) : raw_(std::move(raw)) {}
    bool write(const T& sample) { return raw_->write(&sample); }
    int matched() const { return raw_->matched(); }
    Guid guid() const { return raw_->guid(); }
    void flush(int timeout_ms) { raw_->flush(timeout_ms); }

private:
    std::unique_ptr<RawWriter> raw_;
};

class Participant {
public:
    // throws std::runtime_error naming what failed (a vendor not built, bad config file, no participant).
    static std::shared_ptr<Participant> create(const Options& options);
    virtual ~Participant() = default;
    virtual Vendor vendor() const = 0;

    template <class T> std::unique_ptr<Writer<T>> writer() {
        return std::make_unique<Writer<T>>(raw_writer(topic_of<T>::value));
    }
    // the callback gets each valid sample; it must not outlive what it captures (destroy the reader first).
    template <class T> std::unique_ptr<RawReader> reader(std::function<void(const T&, const Guid& writer)> on_sample) {
        return raw_reader(topic_of<T>::value,
                          [cb = std::move(on_sample)](const void* s, const Guid& w) { cb(*static_cast<const T*>(s), w); });
    }
    template <class T> std::unique_ptr<RawReader> reader(std::function<void(const T&)> on_sample) {
        return reader<T>([cb = std::move(on_sample)](const T& s, const Guid&) { cb(s); });
    }

    virtual std::unique_ptr<RawWriter> raw_writer(Topic topic) = 0;
    virtual std::unique_ptr<RawReader> raw_reader(Topic topic, RawCallback on_sample) = 0;
};

// the status code's IDL name ("OK", "BUSY", ...).
const char* to_string(msg::StatusCode s);
constexpr int n_status_codes = 6;

// bounds on what one request may ask of the server, checked on arrival before any work (decoding, tokenising),
// so that one client cannot occupy the batch worker for everyone (configs/server.yaml, `limits`).
struct RequestLimits {
    size_t max_name_bytes = 128;           // client_id, server_id, model and camera names
    size_t max_instruction_bytes = 1024;   // instructions are a sentence; the model reads max_lang_tokens words
    size_t max_image_bytes = 4u << 20;     // per camera, encoded or raw
    uint32_t max_image_side = 1024;        // width and height of a raw image, or in an encoded image's header
    size_t max_images = 8;                 // camera images in one request
};

// the lengths of every string a request carries (names, instruction) against the limits: the problem (naming
// the bound) or empty. The server checks them first, before it keeps anything of the request.
std::string check_strings(const msg::Request& request, const RequestLimits& limits = {});

// checks a request against a model's metadata and the limits without decoding anything: strings and sizes first,
// then cameras, state length. Returns the problem (naming the bound) or empty. Clients run it before sending,
// the server on arrival; the engine checks the rest. A client's strings are quoted (lit/quote.h).
std::string check_request(const msg::ModelInfo& model, const msg::Request& request, const RequestLimits& limits = {});

// nanoseconds since the epoch on the system clock, the time base of Request::deadline_ns.
int64_t now_ns();

}  // namespace lit::wire
