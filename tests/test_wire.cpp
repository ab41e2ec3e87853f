// test_wire: the Fast DDS adapter's encoding of lit/msg.h (fastdds_types.cpp) against golden bytes.
//
// tests/data/wire/<Type>.cdr are the payloads (encapsulation header + XCDR1) that fastddsgen 2.3's generated
// TopicDataTypes, the adapter's encoding before lit/msg.h, wrote for the samples of wire_samples.h (filled by the
// same functions through fastddsgen's classes). They are an independent reference: a field out of order, a
// wrong width or a padding mistake changes the bytes. Reply.cdr ends with the 16 octets of Reply::requester, added
// to the IDL later (issue 38) and appended to fastddsgen's bytes by hand: octets align to 1, so they follow
// batch_size directly, as idlc's encoding in test_wire_cyclone agrees. test_wire_cyclone checks the Cyclone adapter's
// conversions against the same bytes, and the cross-vendor tests both adapters on the wire.
#include "fastdds_types.h"
#include "lit/msg.h"
#include "wire_samples.h"

#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fastrtps/attributes/PublisherAttributes.h>
#include <fastrtps/attributes/SubscriberAttributes.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;
using lit::wire::Topic;

std::vector<uint8_t> golden(const std::string& type) {
    std::ifstream in(std::string(LIT_SOURCE_DIR) + "/tests/data/wire/" + type + ".cdr", std::ios::binary);
    EXPECT_TRUE(in) << type;
    return {std::istreambuf_iterator<char>(in), {}};
}

struct Type {
    std::unique_ptr<eprosima::fastdds::dds::TopicDataType> type;
    explicit Type(Topic t) : type(lit::wire::make_fastdds_type(t)) {}

    template <class T> std::vector<uint8_t> write(const T& sample) {
        T copy = sample;
        const uint32_t bound = type->getSerializedSizeProvider(&copy)();
        SerializedPayload_t payload(bound);
        EXPECT_TRUE(type->serialize(&copy, &payload));
        EXPECT_LE(payload.length, bound);  // the size provider is an upper bound
        return {payload.data, payload.data + payload.length};
    }
    template <class T> bool read(const std::vector<uint8_t>& bytes, T& sample) {
        SerializedPayload_t payload(uint32_t(bytes.size()));
        if (!bytes.empty()) std::memcpy(payload.data, bytes.data(), bytes.size());
        payload.length = uint32_t(bytes.size());
        return type->deserialize(&payload, &sample);
    }
};

template <class T> void expect_golden(Topic topic, const std::string& name, const T& sample) {
    Type t(topic);
    EXPECT_STREQ(t.type->getName(), ("lit::msg::" + name).c_str());  // the name both vendors match on
    const auto want = golden(name);
    ASSERT_FALSE(want.empty());
    EXPECT_EQ(t.write(sample), want) << name << ": encoded bytes differ from fastddsgen's";
    T back;
    ASSERT_TRUE(t.read(want, back)) << name;
    EXPECT_EQ(t.write(back), want) << name << ": decoding the golden bytes lost or changed a field";
    // every cut short is refused, none throws (the last field always reaches the end)
    for (size_t n = 0; n < want.size(); ++n) {
        T cut;
        EXPECT_FALSE(t.read(std::vector<uint8_t>(want.begin(), want.begin() + n), cut)) << name << " cut to " << n;
    }
}

// Metadata is keyed by server_id (lit.idl): its instance handle is the RTPS key hash, MD5 of the key fields in
// big-endian CDR (the string's length with its NUL, then its bytes), here against openssl's MD5 of those bytes
TEST(Wire, MetadataIsKeyedByServerIdWithTheRtpsKeyHash) {
    Type t(Topic::metadata);
    auto m = wire_samples::metadata();
    ASSERT_EQ(m.server_id(), "replica-b");
    eprosima::fastrtps::rtps::InstanceHandle_t handle;
    ASSERT_TRUE(t.type->getKey(&m, &handle, false));
    FILE* md5 = popen("printf '\\000\\000\\000\\012replica-b\\000' | openssl md5 -binary | od -An -v -tx1", "r");
    ASSERT_TRUE(md5);
    std::vector<uint8_t> want;
    for (unsigned byte; std::fscanf(md5, "%x", &byte) == 1;) want.push_back(uint8_t(byte));
    pclose(md5);
    ASSERT_EQ(want.size(), 16u);
    for (size_t i = 0; i < want.size(); ++i) EXPECT_EQ(handle.value[i], want[i]) << "byte " << i;
    // other models, same server: the same instance; another server: another
    eprosima::fastrtps::rtps::InstanceHandle_t same, other;
    m.models().clear();
    ASSERT_TRUE(t.type->getKey(&m, &same, false));
    m.server_id("replica-c");
    ASSERT_TRUE(t.type->getKey(&m, &other, false));
    EXPECT_EQ(same, handle);
    EXPECT_NE(other, handle);
    Type reply(Topic::policy_reply);  // the other topics are keyless
    auto r = wire_samples::reply();
    EXPECT_FALSE(reply.type->getKey(&r, &other, false));
}

TEST(Wire, EveryTypeEncodesAsFastddsgenDid) {
    expect_golden(Topic::policy_request, "Request", wire_samples::request());
    expect_golden(Topic::policy_reply, "Reply", wire_samples::reply());
    expect_golden(Topic::metadata, "Metadata", wire_samples::metadata());
    expect_golden(Topic::status, "ServerStatus", wire_samples::status());
    expect_golden(Topic::control_request, "ControlRequest", wire_samples::control_request());
    expect_golden(Topic::control_reply, "ControlReply", wire_samples::control_reply());
}

TEST(Wire, DecodedFieldsAreTheSamples) {
    Type t(Topic::policy_request);
    lit::msg::Request r;
    ASSERT_TRUE(t.read(golden("Request"), r));
    const auto want = wire_samples::request();
    EXPECT_EQ(r.client_id(), want.client_id());
    EXPECT_EQ(r.request_id(), want.request_id());
    EXPECT_EQ(r.deadline_ns(), want.deadline_ns());
    EXPECT_EQ(r.seed(), want.seed());
    EXPECT_EQ(r.state(), want.state());
    EXPECT_EQ(r.instruction(), want.instruction());
    ASSERT_EQ(r.images().size(), 2u);
    for (size_t i = 0; i < 2; ++i) {
        EXPECT_EQ(r.images()[i].camera(), want.images()[i].camera());
        EXPECT_EQ(r.images()[i].encoding(), want.images()[i].encoding());
        EXPECT_EQ(r.images()[i].width(), want.images()[i].width());
        EXPECT_EQ(r.images()[i].data(), want.images()[i].data());
    }
    Type m(Topic::metadata);
    lit::msg::Metadata md;
    ASSERT_TRUE(m.read(golden("Metadata"), md));
    ASSERT_EQ(md.models().size(), 2u);
    EXPECT_EQ(md.models()[1].cameras(), wire_samples::model_info(1).cameras());
    EXPECT_EQ(md.models()[1].horizon(), wire_samples::model_info(1).horizon());
}

TEST(Wire, MalformedPayloadsAreRefusedWithoutThrowing) {
    Type t(Topic::policy_request);
    auto bytes = golden("Request");
    lit::msg::Request r;
    // an encapsulation Fast CDR does not know (its BadParamException must not escape)
    auto bad = bytes;
    bad[0] = 0x7f;
    EXPECT_FALSE(t.read(bad, r));
    // the images sequence claiming 2^31 elements
    // (file offsets: encapsulation 0-3, client_id 4-15, padding, request_id 20-27, server_id 28-41, padding,
    // model 44-55, the images' count at 56)
    auto huge = bytes;
    const uint32_t n = 0x80000000u;
    ASSERT_EQ(huge[56], 2);  // the two images
    std::memcpy(&huge[56], &n, 4);
    EXPECT_FALSE(t.read(huge, r));
    EXPECT_FALSE(t.read({}, r));
}

TEST(Wire, TheSizeBoundHoldsForLargeSamples) {
    Type t(Topic::policy_request);
    auto r = wire_samples::request();
    r.images()[0].data(std::vector<uint8_t>(64 * 64 * 3 + 1, 9));
    r.instruction(std::string(1001, 'x'));
    const auto bytes = t.write(r);  // asserts length <= bound
    lit::msg::Request back;
    ASSERT_TRUE(t.read(bytes, back));
    EXPECT_EQ(back.images()[0].data().size(), 64u * 64 * 3 + 1);
    EXPECT_EQ(back.instruction().size(), 1001u);
}

// the QoS has two statements: topic_qos() (the Cyclone adapter, and Fast DDS without profiles) and the shipped
// Fast DDS XML profiles. Read the way Fast DDS reads them, every profile must say what topic_qos() says.
TEST(Wire, TheFastDdsProfilesAgreeWithTopicQos) {
    namespace xml = eprosima::fastrtps::xmlparser;
    namespace dds = eprosima::fastdds::dds;
    const std::pair<Topic, const char*> topics[] = {
        {Topic::policy_request, "policy_request"}, {Topic::policy_reply, "policy_reply"},
        {Topic::control_request, "control_request"}, {Topic::control_reply, "control_reply"},
        {Topic::metadata, "metadata"}, {Topic::status, "status"}};
    for (const char* file : {"fastdds.xml", "fastdds_loopback.xml", "fastdds_discovery.xml"}) {
        // the discovery profile names the compose file's host `discovery`, which Fast DDS resolves on loading
        std::ifstream in(std::string(LIT_SOURCE_DIR) + "/configs/qos/" + file);
        std::string text{std::istreambuf_iterator<char>(in), {}};
        for (size_t at; (at = text.find("<address>discovery</address>")) != std::string::npos;)
            text.replace(at, 28, "<address>127.0.0.1</address>");
        const std::string copy = testing::TempDir() + "/test_wire_" + file;
        std::ofstream(copy) << text;
        xml::XMLProfileManager::DeleteInstance();  // each file on its own: they share profile names
        ASSERT_EQ(xml::XMLProfileManager::loadXMLFile(copy), xml::XMLP_ret::XML_OK) << file;
        for (const auto& [topic, stem] : topics) {
            const auto want = lit::wire::topic_qos(topic);
            const std::string where = std::string(file) + " " + stem;
            eprosima::fastrtps::PublisherAttributes w;
            ASSERT_EQ(xml::XMLProfileManager::fillPublisherAttributes(std::string(stem) + "_writer", w),
                      xml::XMLP_ret::XML_OK) << where;
            eprosima::fastrtps::SubscriberAttributes r;
            ASSERT_EQ(xml::XMLProfileManager::fillSubscriberAttributes(std::string(stem) + "_reader", r),
                      xml::XMLP_ret::XML_OK) << where;
            EXPECT_EQ(w.qos.m_reliability.kind == dds::RELIABLE_RELIABILITY_QOS, want.reliable) << where << " writer";
            EXPECT_EQ(r.qos.m_reliability.kind == dds::RELIABLE_RELIABILITY_QOS, want.reliable) << where << " reader";
            EXPECT_EQ(w.qos.m_durability.kind == dds::TRANSIENT_LOCAL_DURABILITY_QOS, want.transient_local) << where;
            EXPECT_EQ(r.qos.m_durability.kind == dds::TRANSIENT_LOCAL_DURABILITY_QOS, want.transient_local) << where;
            for (const auto* t : {&w.topic, &r.topic}) {
                EXPECT_EQ(t->historyQos.kind, dds::KEEP_LAST_HISTORY_QOS) << where;
                EXPECT_EQ(t->historyQos.depth, want.depth) << where;
            }
        }
    }
    xml::XMLProfileManager::DeleteInstance();
}

}  // namespace
