// cyclone_transport.cpp - the Cyclone DDS adapter: maps the IDL's C++ classes to idlc's C structs and back.
// Writes borrow the C++ buffers (no copy of images); reads take loaned samples and copy them out once.
// Cyclone 0.10 has no XML QoS, so the topic QoS comes from topic_qos() (wire.h); the network settings come
// from the Cyclone config (configs/qos/cyclone*.xml).
#include "adapters.h"
#include "cyclone/lit.h"
#include "lit/wire.h"

#include <dds/dds.h>
#include <dds/security/dds_security_api_defs.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>

namespace lit::wire {
namespace {

// scratch arrays a C view needs (nested structs, string pointer arrays); freed after the write.
struct Arena {
    std::vector<std::unique_ptr<std::byte[]>> blocks;
    template <class T> T* array(size_t n) {
        blocks.push_back(std::make_unique<std::byte[]>(sizeof(T) * (n ? n : 1)));
        return reinterpret_cast<T*>(blocks.back().get());
    }
};

char* str(const std::string& s) { return const_cast<char*>(s.c_str()); }
std::string str(const char* s) { return s ? s : ""; }

template <class Seq, class V> void view(Seq& seq, const std::vector<V>& v) {
    seq._maximum = seq._length = uint32_t(v.size());
    seq._buffer = const_cast<V*>(v.data());
    seq._release = false;
}
template <class Seq, class V> void copy(const Seq& seq, std::vector<V>& v) { v.assign(seq._buffer, seq._buffer + seq._length); }

// nested sequences: a C array in the arena, each element converted.
template <class CSeq, class Cpp, class Fn> void view_each(CSeq& seq, const std::vector<Cpp>& v, Arena& a, Fn fn) {
    using C = std::remove_pointer_t<decltype(seq._buffer)>;
    C* buf = a.array<C>(v.size());
    for (size_t i = 0; i < v.size(); ++i) fn(v[i], buf[i]);
    seq._maximum = seq._length = uint32_t(v.size());
    seq._buffer = buf;
    seq._release = false;
}
template <class CSeq, class Cpp, class Fn> void copy_each(const CSeq& seq, std::vector<Cpp>& v, Fn fn) {
    v.resize(seq._length);
    for (uint32_t i = 0; i < seq._length; ++i) fn(seq._buffer[i], v[i]);
}

void strings_to_c(dds_sequence_string& seq, const std::vector<std::string>& v, Arena& a) {
    view_each(seq, v, a, [](const std::string& s, char*& c) { c = str(s); });
}
void strings_from_c(const dds_sequence_string& seq, std::vector<std::string>& v) {
    copy_each(seq, v, [](char* c, std::string& s) { s = str(c); });
}

// one pair of functions per IDL struct: to_c builds a borrowing view, from_c copies.
void to_c(const msg::Image& m, lit_msg_Image& c, Arena&) {
    c.camera = str(m.camera());
    c.encoding = lit_msg_Encoding(m.encoding());
    c.width = m.width(), c.height = m.height();
    view(c.data, m.data());
}
void from_c(const lit_msg_Image& c, msg::Image& m) {
    m.camera(str(c.camera));
    m.encoding(msg::Encoding(c.encoding));
    m.width(c.width), m.height(c.height);
    copy(c.data, m.data());
}
void to_c(const msg::Request& m, lit_msg_Request& c, Arena& a) {
    c.client_id = str(m.client_id());
    c.request_id = m.request_id();
    c.server_id = str(m.server_id());
    c.model = str(m.model());
    view_each(c.images, m.images(), a, [&a](const msg::Image& i, lit_msg_Image& ci) { to_c(i, ci, a); });
    view(c.state, m.state());
    c.instruction = str(m.instruction());
    c.deadline_ns = m.deadline_ns();
    c.seed = m.seed();
}
void from_c(const lit_msg_Request& c, msg::Request& m) {
    m.client_id(str(c.client_id));
    m.request_id(c.request_id);
    m.server_id(str(c.server_id));
    m.model(str(c.model));
    copy_each(c.images, m.images(), [](const lit_msg_Image& ci, msg::Image& i) { from_c(ci, i); });
    copy(c.state, m.state());
    m.instruction(str(c.instruction));
    m.deadline_ns(c.deadline_ns);
    m.seed(c.seed);
}
void to_c(const msg::Reply& m, lit_msg_Reply& c, Arena&) {
    c.client_id = str(m.client_id());
    c.request_id = m.request_id();
    c.server_id = str(m.server_id());
    c.status = lit_msg_StatusCode(m.status());
    c.message = str(m.message());
    c.model = str(m.model());
    c.version = str(m.version());
    c.horizon = m.horizon(), c.action_dim = m.action_dim();
    view(c.actions, m.actions());
    view(c.goal_pose, m.goal_pose());
    const auto& t = m.timings();
    c.timings = {t.queue_ms(), t.preprocess_ms(), t.inference_ms(), t.batch_size()};
    std::copy(m.requester().begin(), m.requester().end(), c.requester);
}
void from_c(const lit_msg_Reply& c, msg::Reply& m) {
    m.client_id(str(c.client_id));
    m.request_id(c.request_id);
    m.server_id(str(c.server_id));
    m.status(msg::StatusCode(c.status));
    m.message(str(c.message));
    m.model(str(c.model));
    m.version(str(c.version));
    m.horizon(c.horizon), m.action_dim(c.action_dim);
    copy(c.actions, m.actions());
    copy(c.goal_pose, m.goal_pose());
    auto& t = m.timings();
    t.queue_ms(c.timings.queue_ms), t.preprocess_ms(c.timings.preprocess_ms);
    t.inference_ms(c.timings.inference_ms), t.batch_size(c.timings.batch_size);
    std::copy(std::begin(c.requester), std::end(c.requester), m.requester().begin());
}
void to_c(const msg::ModelInfo& m, lit_msg_ModelInfo& c, Arena& a) {
    c.name = str(m.name());
    c.version = str(m.version());
    strings_to_c(c.cameras, m.cameras(), a);
    c.image_size = m.image_size(), c.state_dim = m.state_dim();
    c.action_dim = m.action_dim(), c.horizon = m.horizon();
}
void from_c(const lit_msg_ModelInfo& c, msg::ModelInfo& m) {
    m.name(str(c.name));
    m.version(str(c.version));
    strings_from_c(c.cameras, m.cameras());
    m.image_size(c.image_size), m.state_dim(c.state_dim);
    m.action_dim(c.action_dim), m.horizon(c.horizon);
}
template <class CSeq> void models_to_c(CSeq& seq, const std::vector<msg::ModelInfo>& v, Arena& a) {
    view_each(seq, v, a, [&a](const msg::ModelInfo& i, lit_msg_ModelInfo& ci) { to_c(i, ci, a); });
}
template <class CSeq> void models_from_c(const CSeq& seq, std::vector<msg::ModelInfo>& v) {
    copy_each(seq, v, [](const lit_msg_ModelInfo& ci, msg::ModelInfo& i) { from_c(ci, i); });
}
void to_c(const msg::Metadata& m, lit_msg_Metadata& c, Arena& a) {
    c.server_id = str(m.server_id());
    c.default_model = str(m.default_model());
    models_to_c(c.models, m.models(), a);
}
void from_c(const lit_msg_Metadata& c, msg::Metadata& m) {
    m.server_id(str(c.server_id));
    m.default_model(str(c.default_model));
    models_from_c(c.models, m.models());
}
void to_c(const msg::ServerStatus& m, lit_msg_ServerStatus& c, Arena& a) {
    c.server_id = str(m.server_id());
    c.stamp_ns = m.stamp_ns();
    c.queue_depth = m.queue_depth(), c.max_queue_size = m.max_queue_size();
    c.mean_batch_size = m.mean_batch_size();
    c.p50_ms = m.p50_ms(), c.p90_ms = m.p90_ms(), c.p99_ms = m.p99_ms();
    view(c.counts, m.counts());
    models_to_c(c.models, m.models(), a);
}
void from_c(const lit_msg_ServerStatus& c, msg::ServerStatus& m) {
    m.server_id(str(c.server_id));
    m.stamp_ns(c.stamp_ns);
    m.queue_depth(c.queue_depth), m.max_queue_size(c.max_queue_size);
    m.mean_batch_size(c.mean_batch_size);
    m.p50_ms(c.p50_ms), m.p90_ms(c.p90_ms), m.p99_ms(c.p99_ms);
    copy(c.counts, m.counts());
    models_from_c(c.models, m.models());
}
void to_c(const msg::ControlRequest& m, lit_msg_ControlRequest& c, Arena&) {
    c.client_id = str(m.client_id());
    c.request_id = m.request_id();
    c.op = lit_msg_ControlOp(m.op());
    c.model = str(m.model());
    c.path = str(m.path());
}
void from_c(const lit_msg_ControlRequest& c, msg::ControlRequest& m) {
    m.client_id(str(c.client_id));
    m.request_id(c.request_id);
    m.op(msg::ControlOp(c.op));
    m.model(str(c.model));
    m.path(str(c.path));
}
void to_c(const msg::ControlReply& m, lit_msg_ControlReply& c, Arena& a) {
    c.client_id = str(m.client_id());
    c.request_id = m.request_id();
    c.server_id = str(m.server_id());
    c.status = lit_msg_StatusCode(m.status());
    c.message = str(m.message());
    models_to_c(c.models, m.models(), a);
}
void from_c(const lit_msg_ControlReply& c, msg::ControlReply& m) {
    m.client_id(str(c.client_id));
    m.request_id(c.request_id);
    m.server_id(str(c.server_id));
    m.status(msg::StatusCode(c.status));
    m.message(str(c.message));
    models_from_c(c.models, m.models());
}

// what the adapter needs of one topic's type, erased to void*.
struct Binding {
    const dds_topic_descriptor_t* desc;
    bool (*write)(dds_entity_t writer, const void* cpp);  // false: refused (history full past the blocking time)
    std::shared_ptr<void> (*make_cpp)();
    void (*from)(const void* c, void* cpp);
};
template <class Cpp, class C> Binding bind(const dds_topic_descriptor_t* desc) {
    return {desc,
            [](dds_entity_t w, const void* cpp) {
                Arena a;
                C c{};
                to_c(*static_cast<const Cpp*>(cpp), c, a);
                return dds_write(w, &c) >= 0;
            },
            [] { return std::shared_ptr<void>(std::make_shared<Cpp>()); },
            [](const void* c, void* cpp) { from_c(*static_cast<const C*>(c), *static_cast<Cpp*>(cpp)); }};
}
Binding binding(Topic t) {
    switch (t) {
        case Topic::policy_request: return bind<msg::Request, lit_msg_Request>(&lit_msg_Request_desc);
        case Topic::policy_reply: return bind<msg::Reply, lit_msg_Reply>(&lit_msg_Reply_desc);
        case Topic::control_request:
            return bind<msg::ControlRequest, lit_msg_ControlRequest>(&lit_msg_ControlRequest_desc);
        case Topic::control_reply: return bind<msg::ControlReply, lit_msg_ControlReply>(&lit_msg_ControlReply_desc);
        case Topic::metadata: return bind<msg::Metadata, lit_msg_Metadata>(&lit_msg_Metadata_desc);
        case Topic::status: return bind<msg::ServerStatus, lit_msg_ServerStatus>(&lit_msg_ServerStatus_desc);
    }
    throw std::logic_error("unknown topic");
}

dds_qos_t* make_qos(Topic t) {
    const TopicQos tq = topic_qos(t);
    dds_qos_t* q = dds_create_qos();
    dds_qset_reliability(q, tq.reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT, DDS_SECS(1));
    dds_qset_durability(q, tq.transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, tq.depth);
    return q;
}

// the standard DDS Security plugins, loaded by Cyclone from shared libraries named in participant properties.
// Debian keeps them outside the linker path; CMake finds the folder (LIT_CYCLONE_SECURITY_DIR).
void add_security(dds_qos_t* q, const EnclaveFiles& f) {
    const auto set = [q](const char* name, const std::string& value) { dds_qset_prop(q, name, value.c_str()); };
    const std::string dir = LIT_CYCLONE_SECURITY_DIR;
    set(DDS_SEC_PROP_AUTH_LIBRARY_PATH, dir + "libdds_security_auth.so");
    set(DDS_SEC_PROP_AUTH_LIBRARY_INIT, "init_authentication");
    set(DDS_SEC_PROP_AUTH_LIBRARY_FINALIZE, "finalize_authentication");
    set(DDS_SEC_PROP_ACCESS_LIBRARY_PATH, dir + "libdds_security_ac.so");
    set(DDS_SEC_PROP_ACCESS_LIBRARY_INIT, "init_access_control");
    set(DDS_SEC_PROP_ACCESS_LIBRARY_FINALIZE, "finalize_access_control");
    set(DDS_SEC_PROP_CRYPTO_LIBRARY_PATH, dir + "libdds_security_crypto.so");
    set(DDS_SEC_PROP_CRYPTO_LIBRARY_INIT, "init_crypto");
    set(DDS_SEC_PROP_CRYPTO_LIBRARY_FINALIZE, "finalize_crypto");
    set(DDS_SEC_PROP_AUTH_IDENTITY_CA, f.identity_ca);
    set(DDS_SEC_PROP_AUTH_IDENTITY_CERT, f.certificate);
    set(DDS_SEC_PROP_AUTH_PRIV_KEY, f.private_key);
    set(DDS_SEC_PROP_ACCESS_PERMISSIONS_CA, f.permissions_ca);
    set(DDS_SEC_PROP_ACCESS_GOVERNANCE, f.governance);
    set(DDS_SEC_PROP_ACCESS_PERMISSIONS, f.permissions);
}

// OpenSSL frees its state in an atexit handler, registered when the security plugins first use it, while
// Cyclone's threads may still encrypt (deleted writers linger for acks): a crash at exit. A handler registered
// after OpenSSL's runs before it and stops Cyclone first.
void stop_cyclone_before_openssl() {
    static std::once_flag once;
    std::call_once(once, [] { std::atexit([] { dds_delete(DDS_CYCLONEDDS_HANDLE); }); });
}

class CycloneWriter final : public RawWriter {
public:
    CycloneWriter(dds_entity_t w, Binding b) : w_(w), b_(b) {}
    ~CycloneWriter() override { dds_delete(w_); }
    bool write(const void* sample) override { return b_.write(w_, sample); }
    Guid guid() const override {
        dds_guid_t g{};
        dds_get_guid(w_, &g);
        Guid out;
        std::copy(std::begin(g.v), std::end(g.v), out.begin());
        return out;
    }
    int matched() const override {
        dds_publication_matched_status_t s{};
        dds_get_publication_matched_status(w_, &s);
        return int(s.current_count);
    }
    void flush(int timeout_ms) override { dds_wait_for_acks(w_, DDS_MSECS(timeout_ms)); }

private:
    dds_entity_t w_;
    Binding b_;
};

class CycloneReader final : public RawReader {
public:
    CycloneReader(Binding b, RawCallback cb) : b_(b), cb_(std::move(cb)), sample_(b.make_cpp()) {}
    // dds_delete waits for a running listener callback, so the callback never sees a dead reader.
    ~CycloneReader() override { dds_delete(r_); }
    void attach(dds_entity_t r) { r_ = r; }
    int matched() const override {
        dds_subscription_matched_status_t s{};
        dds_get_subscription_matched_status(r_, &s);
        return int(s.current_count);
    }
    static void on_data_available(dds_entity_t reader, void* arg) {
        auto* self = static_cast<CycloneReader*>(arg);
        constexpr int max = 16;
        void* samples[max];
        dds_sample_info_t infos[max];
        for (;;) {
            samples[0] = nullptr;  // null: Cyclone lends its own buffers
            const int n = dds_take(reader, samples, infos, max, max);
            if (n <= 0) break;
            for (int i = 0; i < n; ++i)
                if (infos[i].valid_data) {
                    self->b_.from(samples[i], self->sample_.get());
                    self->cb_(self->sample_.get(), writer_of(reader, infos[i].publication_handle));
                }
            dds_return_loan(reader, samples, n);
        }
    }

private:
    // the GUID of a matched writer, as the sample info names it by its local handle (zero if it left meanwhile)
    static Guid writer_of(dds_entity_t reader, dds_instance_handle_t handle) {
        Guid out{};
        if (dds_builtintopic_endpoint_t* w = dds_get_matched_publication_data(reader, handle)) {
            std::copy(std::begin(w->key.v), std::end(w->key.v), out.begin());
            dds_builtintopic_free_endpoint(w);
        }
        return out;
    }

    Binding b_;
    RawCallback cb_;
    std::shared_ptr<void> sample_;
    dds_entity_t r_ = 0;
};

class CycloneParticipant final : public Participant {
public:
    explicit CycloneParticipant(const Options& o) {
        if (!o.cyclone_config.empty()) {
            // a path becomes a file:// URI; inline XML is passed as is. The first config of a domain wins.
            const std::string cfg = o.cyclone_config.front() == '<'
                                        ? o.cyclone_config
                                        : "file://" + std::filesystem::absolute(o.cyclone_config).string();
            const dds_entity_t d = dds_create_domain(dds_domainid_t(o.domain), cfg.c_str());
            if (d < 0 && d != DDS_RETCODE_PRECONDITION_NOT_MET)
                throw std::runtime_error("cyclone: cannot create domain " + std::to_string(o.domain) + " with " +
                                         o.cyclone_config + ": " + dds_strretcode(d));
        }
        // the files are checked before any QoS is allocated: a missing one throws and leaks nothing
        const auto files = o.security_enclave.empty() ? std::optional<EnclaveFiles>() : enclave_files(o.security_enclave);
        dds_qos_t* q = dds_create_qos();
        if (files) add_security(q, *files);
        p_ = dds_create_participant(dds_domainid_t(o.domain), q, nullptr);
        dds_delete_qos(q);
        if (p_ < 0) throw std::runtime_error(std::string("cyclone: cannot create a participant: ") + dds_strretcode(p_));
        if (files) stop_cyclone_before_openssl();
    }
    ~CycloneParticipant() override { dds_delete(p_); }
    Vendor vendor() const override { return Vendor::cyclone; }

    std::unique_ptr<RawWriter> raw_writer(Topic t) override {
        const Binding b = binding(t);
        const dds_entity_t topic = topic_for(t, b);  // may throw (access control): before anything is allocated
        dds_qos_t* q = make_qos(t);
        const dds_entity_t w = dds_create_writer(p_, topic, q, nullptr);
        dds_delete_qos(q);
        if (w < 0)
            throw std::runtime_error(std::string("cyclone: cannot create the writer of ") + topic_name(t) + ": " +
                                     dds_strretcode(w));
        return std::make_unique<CycloneWriter>(w, b);
    }

    std::unique_ptr<RawReader> raw_reader(Topic t, RawCallback cb) override {
        const Binding b = binding(t);
        const dds_entity_t topic = topic_for(t, b);  // may throw (access control): before anything is allocated
        auto reader = std::make_unique<CycloneReader>(b, std::move(cb));
        dds_listener_t* l = dds_create_listener(reader.get());
        dds_lset_data_available(l, &CycloneReader::on_data_available);
        dds_qos_t* q = make_qos(t);
        const dds_entity_t r = dds_create_reader(p_, topic, q, l);
        dds_delete_qos(q);
        dds_delete_listener(l);
        if (r < 0)
            throw std::runtime_error(std::string("cyclone: cannot create the reader of ") + topic_name(t) + ": " +
                                     dds_strretcode(r));
        reader->attach(r);
        return reader;
    }

private:
    dds_entity_t topic_for(Topic t, const Binding& b) {
        std::lock_guard lock(mutex_);
        if (auto it = topics_.find(t); it != topics_.end()) return it->second;
        const dds_entity_t topic = dds_create_topic(p_, b.desc, topic_name(t), nullptr, nullptr);
        if (topic < 0)
            throw std::runtime_error(std::string("cyclone: cannot create topic ") + topic_name(t) + ": " +
                                     dds_strretcode(topic));
        return topics_[t] = topic;
    }

    dds_entity_t p_ = 0;
    std::mutex mutex_;
    std::map<Topic, dds_entity_t> topics_;
};

}  // namespace

std::shared_ptr<Participant> make_cyclone_participant(const Options& options) {
    return std::make_shared<CycloneParticipant>(options);
}

}  // namespace lit::wire
