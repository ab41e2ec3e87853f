// test_wire_cyclone: the Cyclone adapter's hand-written conversions between lit/msg.h and idlc's C structs
// (idl/src/cyclone_transport.cpp), every type, every field, both directions, against the same independent
// reference as test_wire: the payloads fastddsgen 2.3's generated types wrote for wire_samples.h
// (tests/data/wire/<Type>.cdr).
//
// Out: a sample written through lit::wire (C++ -> C struct -> Cyclone's encoder) is taken as serialized CDR by a
// raw Cyclone reader of the same topic; its bytes must be the golden payload. A field dropped, swapped or
// truncated by to_c changes them.
// In: the golden payload is written as serialized CDR by a raw Cyclone writer; lit::wire's reader (Cyclone's
// decoder -> C struct -> C++) hands over a sample, which written out again must give the golden bytes back. A
// field that from_c drops or garbles changes them.
// Everything stays in one process (Cyclone delivers locally), on a domain no other test uses.
#include "lit/msg.h"
#include "lit/wire.h"
#include "wire_samples.h"

#include "cyclone/lit.h"  // idlc's topic descriptors, generated into the build tree

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <fstream>
#include <iterator>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace {

using lit::wire::Topic;
using Bytes = std::vector<uint8_t>;
using Clock = std::chrono::steady_clock;
constexpr int domain = 210;

Bytes golden(const std::string& type) {
    std::ifstream in(std::string(LIT_SOURCE_DIR) + "/tests/data/wire/" + type + ".cdr", std::ios::binary);
    EXPECT_TRUE(in) << type;
    return {std::istreambuf_iterator<char>(in), {}};
}

// a payload as the receiver reads it: the representation id (2 bytes) and the body without the padding that the
// encapsulation options' last two bits count (XTypes 1.3, 7.6.3.1.2). Cyclone pads a body to 4 bytes and says
// so there; fastddsgen's payloads are unpadded with options 0. Both are valid and every reader reads them alike.
Bytes content(const Bytes& payload) {
    if (payload.size() < 4) return payload;
    const size_t padding = payload[3] & 3u;
    Bytes out(payload.begin(), payload.begin() + 2);
    out.insert(out.end(), payload.begin() + 4, payload.end() - std::min(padding, payload.size() - 4));
    return out;
}

bool eventually(const std::function<bool()>& done, std::chrono::milliseconds limit = std::chrono::seconds(10)) {
    const auto end = Clock::now() + limit;
    while (!done()) {
        if (Clock::now() > end) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return true;
}

// a raw Cyclone participant beside lit::wire's, on the same topic with idlc's descriptor, moving serialized CDR
class RawCyclone {
public:
    RawCyclone(Topic t, const dds_topic_descriptor_t* desc) {
        participant_ = dds_create_participant(domain, nullptr, nullptr);
        EXPECT_GT(participant_, 0) << dds_strretcode(participant_);
        topic_ = dds_create_topic(participant_, desc, lit::wire::topic_name(t), nullptr, nullptr);
        EXPECT_GT(topic_, 0) << dds_strretcode(topic_);
        // the reader asks the least (volatile) and ignores its own participant's writer; the writer offers the
        // most (transient local): each matches every lit endpoint of the topic and nothing else
        // (a best-effort topic's writer offers no reliability to ask for; locally nothing is lost either way)
        dds_qos_t* q = dds_create_qos();
        dds_qset_reliability(q, lit::wire::topic_qos(t).reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT,
                             DDS_SECS(1));
        dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
        dds_qset_ignorelocal(q, DDS_IGNORELOCAL_PARTICIPANT);
        reader_ = dds_create_reader(participant_, topic_, q, nullptr);
        dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
        dds_qset_durability(q, DDS_DURABILITY_TRANSIENT_LOCAL);
        writer_ = dds_create_writer(participant_, topic_, q, nullptr);
        dds_delete_qos(q);
        EXPECT_GT(reader_, 0);
        EXPECT_GT(writer_, 0);
    }
    ~RawCyclone() { dds_delete(participant_); }

    int writers_matched() const {
        dds_subscription_matched_status_t s{};
        dds_get_subscription_matched_status(reader_, &s);
        return int(s.current_count);
    }
    int readers_matched() const {
        dds_publication_matched_status_t s{};
        dds_get_publication_matched_status(writer_, &s);
        return int(s.current_count);
    }

    // the next sample's serialized form (encapsulation header + XCDR), empty after 10 s without one
    Bytes take() {
        Bytes out;
        eventually([&] {
            ddsi_serdata* d = nullptr;
            dds_sample_info_t info;
            if (dds_takecdr(reader_, &d, 1, &info, DDS_ANY_STATE) != 1) return false;
            if (info.valid_data) {
                out.resize(ddsi_serdata_size(d));
                ddsi_serdata_to_ser(d, 0, out.size(), out.data());
                type_ = d->type;  // the topic's sertype, which write() needs
            }
            ddsi_serdata_unref(d);
            return !out.empty();
        });
        return out;
    }

    // writes a serialized sample as it came off the wire; needs take() to have run once (the sertype)
    void write(const Bytes& payload) {
        ASSERT_NE(type_, nullptr);
        ddsrt_iovec_t iov;
        iov.iov_base = const_cast<uint8_t*>(payload.data());
        iov.iov_len = static_cast<ddsrt_iov_len_t>(payload.size());
        ddsi_serdata* d = ddsi_serdata_from_ser_iov(type_, SDK_DATA, 1, &iov, payload.size());
        ASSERT_NE(d, nullptr) << "Cyclone refused the golden payload";
        ASSERT_EQ(dds_writecdr(writer_, d), DDS_RETCODE_OK);  // takes the reference
    }

private:
    dds_entity_t participant_ = 0, topic_ = 0, reader_ = 0, writer_ = 0;
    const ddsi_sertype* type_ = nullptr;
};

std::shared_ptr<lit::wire::Participant> cyclone() {
    static auto p = [] {
        lit::wire::Options o;
        o.vendor = lit::wire::Vendor::cyclone;
        o.domain = domain;
        o.cyclone_config = lit::wire::resolve_shipped_path("configs/qos/cyclone_loopback.xml");
        return lit::wire::Participant::create(o);
    }();
    return p;
}

template <class T> void expect_round_trip(const dds_topic_descriptor_t* desc, const std::string& name, const T& sample) {
    SCOPED_TRACE(name);
    constexpr Topic topic = lit::wire::topic_of<T>::value;
    const Bytes want = golden(name);
    ASSERT_FALSE(want.empty());
    RawCyclone raw(topic, desc);

    // out: lit/msg.h -> to_c -> Cyclone's encoder
    auto writer = cyclone()->writer<T>();
    ASSERT_TRUE(eventually([&] { return writer->matched() > 0 && raw.writers_matched() > 0; }));
    ASSERT_TRUE(writer->write(sample));
    const Bytes out = raw.take();
    ASSERT_FALSE(out.empty()) << "nothing reached the raw reader";
    EXPECT_EQ(content(out), content(want)) << "Cyclone's encoding of the lit sample differs from fastddsgen's";
    writer.reset();  // its history (metadata is transient local) must not reach the reader below

    // in: golden bytes -> Cyclone's decoder -> from_c -> lit/msg.h
    std::mutex m;
    std::condition_variable cv;
    std::optional<T> received;
    auto reader = cyclone()->reader<T>([&](const T& s) {
        std::lock_guard lock(m);
        if (!received) received = s;
        cv.notify_all();
    });
    ASSERT_TRUE(eventually([&] { return reader->matched() > 0 && raw.readers_matched() > 0; }));
    raw.write(want);
    T back;
    {
        std::unique_lock lock(m);
        ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(10), [&] { return received.has_value(); }))
            << "the golden payload never reached lit's reader";
        back = *received;
    }
    // and out again: every field must have survived the trip
    writer = cyclone()->writer<T>();
    ASSERT_TRUE(eventually([&] { return raw.writers_matched() > 0; }));
    ASSERT_TRUE(writer->write(back));
    EXPECT_EQ(content(raw.take()), content(want)) << "decoding the golden bytes through from_c lost or changed a field";
}

TEST(WireCyclone, RequestRoundTripsEveryField) {
    expect_round_trip(&lit_msg_Request_desc, "Request", wire_samples::request());
}
TEST(WireCyclone, ReplyRoundTripsEveryField) { expect_round_trip(&lit_msg_Reply_desc, "Reply", wire_samples::reply()); }
TEST(WireCyclone, MetadataRoundTripsEveryField) {
    expect_round_trip(&lit_msg_Metadata_desc, "Metadata", wire_samples::metadata());
}
TEST(WireCyclone, ServerStatusRoundTripsEveryField) {
    expect_round_trip(&lit_msg_ServerStatus_desc, "ServerStatus", wire_samples::status());
}
TEST(WireCyclone, ControlRequestRoundTripsEveryField) {
    expect_round_trip(&lit_msg_ControlRequest_desc, "ControlRequest", wire_samples::control_request());
}
TEST(WireCyclone, ControlReplyRoundTripsEveryField) {
    expect_round_trip(&lit_msg_ControlReply_desc, "ControlReply", wire_samples::control_reply());
}

}  // namespace
