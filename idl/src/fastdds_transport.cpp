// fastdds_transport.cpp - the Fast DDS adapter: QoS comes from the XML profiles (configs/qos/fastdds*.xml):
// participant "lit_participant", data_writer "<topic>_writer", data_reader "<topic>_reader".
#include "adapters.h"
#include "fastdds_types.h"
#include "lit/wire.h"

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>

namespace lit::wire {
namespace {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

const char* profile_stem(Topic t) {
    switch (t) {
        case Topic::policy_request: return "policy_request";
        case Topic::policy_reply: return "policy_reply";
        case Topic::control_request: return "control_request";
        case Topic::control_reply: return "control_reply";
        case Topic::metadata: return "metadata";
        case Topic::status: return "status";
    }
    return "";
}

// Fast DDS's own log (XML parser, transports, discovery) through spdlog: our format and level, none of its
// colour codes; warnings and errors only (its info level is compiled out of release builds anyway).
class SpdlogConsumer : public dds::LogConsumer {
public:
    void Consume(const dds::Log::Entry& e) override {
        const auto level = e.kind == dds::Log::Kind::Error                       ? spdlog::level::err
                           : e.kind == dds::Log::Kind::Warning && !expected(e) ? spdlog::level::warn
                                                                                 : spdlog::level::debug;
        spdlog::log(level, "fastdds [{}] {}", e.context.category ? e.context.category : "", e.message);
    }

private:
    // a Cyclone endpoint that leaves sends its key twice: as a key hash (GenerateKeyhash, configs/qos/cyclone*.xml),
    // which Fast DDS reads, and serialized, which it ignores with this warning every time
    static bool expected(const dds::Log::Entry& e) {
        return e.message.find("Ignoring Serialized Payload for too large key-only data") != std::string::npos;
    }
};

void route_fastdds_log() {
    static std::once_flag once;
    std::call_once(once, [] {
        dds::Log::ClearConsumers();
        dds::Log::RegisterConsumer(std::make_unique<SpdlogConsumer>());
        dds::Log::SetVerbosity(dds::Log::Kind::Warning);
    });
}

// the factory parses a profiles file once per process; parsing it twice reports duplicate profiles.
void load_profiles(const std::string& path) {
    static std::mutex mutex;
    static std::set<std::string> loaded;
    std::lock_guard lock(mutex);
    if (loaded.count(path)) return;
    if (dds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(path) != ReturnCode_t::RETCODE_OK)
        throw std::runtime_error("fastdds: cannot load XML profiles " + path);
    loaded.insert(path);
}

// the builtin DDS Security plugins (compiled into Debian's libfastrtps), configured by properties.
void add_security(dds::DomainParticipantQos& qos, const EnclaveFiles& f) {
    auto& props = qos.properties().properties();
    const auto set = [&](const std::string& name, const std::string& value) { props.emplace_back(name, value); };
    set("dds.sec.auth.plugin", "builtin.PKI-DH");
    set("dds.sec.auth.builtin.PKI-DH.identity_ca", f.identity_ca);
    set("dds.sec.auth.builtin.PKI-DH.identity_certificate", f.certificate);
    set("dds.sec.auth.builtin.PKI-DH.private_key", f.private_key);
    set("dds.sec.access.plugin", "builtin.Access-Permissions");
    set("dds.sec.access.builtin.Access-Permissions.permissions_ca", f.permissions_ca);
    set("dds.sec.access.builtin.Access-Permissions.governance", f.governance);
    set("dds.sec.access.builtin.Access-Permissions.permissions", f.permissions);
    set("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

class FastParticipant;

// the GUID as both vendors carry it on the wire: the participant prefix, then the entity id
Guid guid_of(const eprosima::fastrtps::rtps::GUID_t& g) {
    Guid out;
    std::copy(std::begin(g.guidPrefix.value), std::end(g.guidPrefix.value), out.begin());
    std::copy(std::begin(g.entityId.value), std::end(g.entityId.value), out.begin() + 12);
    return out;
}

class FastWriter final : public RawWriter {
public:
    FastWriter(std::shared_ptr<FastParticipant> owner, dds::DataWriter* writer) : owner_(std::move(owner)), w_(writer) {}
    ~FastWriter() override;
    bool write(const void* sample) override { return w_->write(const_cast<void*>(sample)); }
    Guid guid() const override { return guid_of(w_->guid()); }
    int matched() const override {
        dds::PublicationMatchedStatus s;
        w_->get_publication_matched_status(s);
        return s.current_count;
    }
    void flush(int timeout_ms) override {
        w_->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(timeout_ms / 1000, (timeout_ms % 1000) * 1000000u));
    }

private:
    std::shared_ptr<FastParticipant> owner_;
    dds::DataWriter* w_;
};

class FastReader final : public RawReader, public dds::DataReaderListener {
public:
    FastReader(std::shared_ptr<FastParticipant> owner, dds::TopicDataType* type, RawCallback cb)
        : owner_(std::move(owner)), type_(type), cb_(std::move(cb)), sample_(type->createData()) {}
    ~FastReader() override;
    void attach(dds::DataReader* r) { r_ = r; }
    int matched() const override {
        dds::SubscriptionMatchedStatus s;
        r_->get_subscription_matched_status(s);
        return s.current_count;
    }
    // one listener thread per participant calls this; sample_ is reused across takes.
    void on_data_available(dds::DataReader* reader) override {
        dds::SampleInfo info;
        while (reader->take_next_sample(sample_, &info) == ReturnCode_t::RETCODE_OK)
            if (info.valid_data) cb_(sample_, guid_of(info.sample_identity.writer_guid()));
    }

private:
    std::shared_ptr<FastParticipant> owner_;
    dds::TopicDataType* type_;
    RawCallback cb_;
    void* sample_;
    dds::DataReader* r_ = nullptr;
};

class FastParticipant final : public Participant, public std::enable_shared_from_this<FastParticipant> {
public:
    explicit FastParticipant(const Options& o) {
        route_fastdds_log();
        auto* factory = dds::DomainParticipantFactory::get_instance();
        dds::DomainParticipantQos qos = dds::PARTICIPANT_QOS_DEFAULT;
        if (!o.fastdds_profiles.empty()) {
            load_profiles(o.fastdds_profiles);
            if (factory->get_participant_qos_from_profile("lit_participant", qos) != ReturnCode_t::RETCODE_OK)
                throw std::runtime_error("fastdds: no participant profile lit_participant in " + o.fastdds_profiles);
        }
        if (!o.security_enclave.empty()) add_security(qos, enclave_files(o.security_enclave));
        p_ = factory->create_participant(o.domain, qos);
        if (!p_) throw std::runtime_error("fastdds: cannot create a participant on domain " + std::to_string(o.domain));
        pub_ = p_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
        sub_ = p_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
        use_profiles_ = !o.fastdds_profiles.empty();
    }
    ~FastParticipant() override {
        p_->delete_contained_entities();
        dds::DomainParticipantFactory::get_instance()->delete_participant(p_);
    }
    Vendor vendor() const override { return Vendor::fastdds; }

    std::unique_ptr<RawWriter> raw_writer(Topic t) override {
        std::lock_guard lock(mutex_);
        dds::Topic* topic = topic_for(t);
        const std::string profile = std::string(profile_stem(t)) + "_writer";
        dds::DataWriter* w = use_profiles_ ? pub_->create_datawriter_with_profile(topic, profile)
                                           : pub_->create_datawriter(topic, default_writer_qos(t));
        if (!w) throw std::runtime_error(std::string("fastdds: cannot create the writer of ") + topic_name(t) +
                                         " (profile " + profile + ")");
        return std::make_unique<FastWriter>(shared_from_this(), w);
    }

    std::unique_ptr<RawReader> raw_reader(Topic t, RawCallback cb) override {
        std::lock_guard lock(mutex_);
        dds::Topic* topic = topic_for(t);
        auto reader = std::make_unique<FastReader>(shared_from_this(), types_.at(t).get(), std::move(cb));
        const std::string profile = std::string(profile_stem(t)) + "_reader";
        dds::DataReader* r = use_profiles_ ? sub_->create_datareader_with_profile(topic, profile, reader.get())
                                           : sub_->create_datareader(topic, default_reader_qos(t), reader.get());
        if (!r) throw std::runtime_error(std::string("fastdds: cannot create the reader of ") + topic_name(t) +
                                         " (profile " + profile + ")");
        reader->attach(r);
        return reader;
    }

    void remove(dds::DataWriter* w) {
        std::lock_guard lock(mutex_);
        pub_->delete_datawriter(w);
    }
    void remove(dds::DataReader* r) {
        std::lock_guard lock(mutex_);
        r->set_listener(nullptr);
        sub_->delete_datareader(r);
    }

private:
    dds::Topic* topic_for(Topic t) {
        if (auto it = topics_.find(t); it != topics_.end()) return it->second;
        dds::TypeSupport type(make_fastdds_type(t));  // refuses malformed payloads
        // no TypeObject on the wire: Cyclone ignores endpoints that carry one it cannot read.
        type->auto_fill_type_information(false);
        type->auto_fill_type_object(false);
        type.register_type(p_);
        types_.emplace(t, type);
        dds::Topic* topic = p_->create_topic(topic_name(t), type.get_type_name(), dds::TOPIC_QOS_DEFAULT);
        if (!topic) throw std::runtime_error(std::string("fastdds: cannot create topic ") + topic_name(t));
        topics_[t] = topic;
        return topic;
    }
    // without a profiles file: the shared topic table (wire.h), vendor defaults otherwise.
    template <class Q> static Q qos_of(Topic t, Q q) {
        const TopicQos tq = topic_qos(t);
        q.reliability().kind = tq.reliable ? dds::RELIABLE_RELIABILITY_QOS : dds::BEST_EFFORT_RELIABILITY_QOS;
        q.durability().kind = tq.transient_local ? dds::TRANSIENT_LOCAL_DURABILITY_QOS : dds::VOLATILE_DURABILITY_QOS;
        q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
        q.history().depth = tq.depth;
        if (tq.instances > 1) {  // Fast DDS keeps 10 instances unless told
            q.resource_limits().max_instances = tq.instances;
            q.resource_limits().max_samples_per_instance = tq.depth;
            q.resource_limits().max_samples = tq.instances * tq.depth;
        }
        return q;
    }
    static dds::DataWriterQos default_writer_qos(Topic t) { return qos_of(t, dds::DATAWRITER_QOS_DEFAULT); }
    static dds::DataReaderQos default_reader_qos(Topic t) { return qos_of(t, dds::DATAREADER_QOS_DEFAULT); }

    dds::DomainParticipant* p_ = nullptr;
    dds::Publisher* pub_ = nullptr;
    dds::Subscriber* sub_ = nullptr;
    bool use_profiles_ = false;
    std::mutex mutex_;
    std::map<Topic, dds::Topic*> topics_;
    std::map<Topic, dds::TypeSupport> types_;
};

FastWriter::~FastWriter() { owner_->remove(w_); }
FastReader::~FastReader() {
    if (r_) owner_->remove(r_);  // null: its creation was refused
    type_->deleteData(sample_);
}

}  // namespace

std::shared_ptr<Participant> make_fastdds_participant(const Options& options) {
    return std::make_shared<FastParticipant>(options);
}

void flush_fastdds_logs() { dds::Log::Flush(); }

}  // namespace lit::wire
