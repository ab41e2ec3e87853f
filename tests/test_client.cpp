// test_client: lit::Client on a transport the test plays (no DDS): what it tells its caller when a request cannot
// go out (a writer that refuses, the max_in_flight bound filled by a server that never answers), and which replica
// it picks after one timed out.
#include "lit/client.h"

#include <gtest/gtest.h>

#include <future>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace std::chrono_literals;
namespace msg = lit::msg;
namespace wire = lit::wire;

// servers announced on the metadata topic, every endpoint matched; request writes are recorded (the server each
// names) and accepted or refused, and nothing ever answers them.
class PlayedTransport : public wire::Participant {
public:
    explicit PlayedTransport(bool accept_writes, std::vector<std::string> servers = {"s"})
        : accept_(accept_writes), servers_(std::move(servers)) {}
    wire::Vendor vendor() const override { return wire::Vendor::cyclone; }
    std::unique_ptr<wire::RawWriter> raw_writer(wire::Topic topic) override {
        return std::make_unique<Writer>(*this, topic);
    }
    std::unique_ptr<wire::RawReader> raw_reader(wire::Topic topic, wire::RawCallback on_sample) override {
        if (topic == wire::Topic::metadata)
            for (const auto& id : servers_) {
                msg::ModelInfo model;
                model.name("tiny");
                msg::Metadata m;
                m.server_id(id);
                m.default_model("tiny");
                m.models({model});
                on_sample(&m, wire::Guid{});
            }
        return std::make_unique<Reader>();
    }
    int written() const {
        std::lock_guard lock(mutex_);
        return int(addressed_.size());
    }
    std::vector<std::string> addressed() const {  // the server of every request written, in order
        std::lock_guard lock(mutex_);
        return addressed_;
    }
    bool eventually_written(int n) const {
        for (auto until = std::chrono::steady_clock::now() + 2s; std::chrono::steady_clock::now() < until;
             std::this_thread::sleep_for(1ms))
            if (written() == n) return true;
        return false;
    }

private:
    struct Writer : wire::RawWriter {
        Writer(PlayedTransport& t, wire::Topic topic) : t(t), topic(topic) {}
        bool write(const void* sample) override {
            if (topic != wire::Topic::policy_request) return true;
            std::lock_guard lock(t.mutex_);
            t.addressed_.push_back(static_cast<const msg::Request*>(sample)->server_id());
            return t.accept_;
        }
        int matched() const override { return 1; }
        wire::Guid guid() const override { return {}; }
        void flush(int) override {}
        PlayedTransport& t;
        wire::Topic topic;
    };
    struct Reader : wire::RawReader {
        int matched() const override { return 1; }
    };
    const bool accept_;
    const std::vector<std::string> servers_;
    mutable std::mutex mutex_;
    std::vector<std::string> addressed_;
};

lit::Observation observation() {
    lit::Observation o;
    o.instruction = "pick up the red cube";
    o.state = {0, 0, 0, 0, 0, 0, 0, 0};
    return o;
}

TEST(Client, AWriteTheTransportRefusesIsReportedAsNotSentAndRetried) {
    auto transport = std::make_shared<PlayedTransport>(false);
    lit::ClientOptions o;
    o.participant = transport;
    o.timeout = 5000ms;  // a refused write must not wait for it
    o.max_attempts = 3;
    o.backoff = 1ms;
    lit::Client client(o);
    const auto start = std::chrono::steady_clock::now();
    const lit::InferResult r = client.infer(observation());
    EXPECT_LT(std::chrono::steady_clock::now() - start, 1000ms);
    EXPECT_EQ(r.reply.status(), msg::BUSY);
    EXPECT_EQ(r.reply.server_id(), "");  // said by the client, not by a server
    EXPECT_EQ(r.reply.message().rfind("not sent: the DDS writer refused the request to s", 0), 0u) << r.reply.message();
    EXPECT_EQ(r.attempts, 3);
    EXPECT_EQ(transport->written(), 3);
}

TEST(Client, PastMaxInFlightARequestIsRefusedAtOnceUnsent) {
    auto transport = std::make_shared<PlayedTransport>(true);
    lit::ClientOptions o;
    o.participant = transport;
    o.timeout = 1500ms;  // the whole test well within the 3 s a server stays live without a status
    o.max_attempts = 1;
    o.max_in_flight = 2;
    lit::Client client(o);
    auto first = client.infer_async(observation()), second = client.infer_async(observation());
    ASSERT_TRUE(transport->eventually_written(2));  // both sent, waiting for a reply that never comes
    const auto start = std::chrono::steady_clock::now();
    const lit::InferResult third = client.infer(observation());
    EXPECT_LT(std::chrono::steady_clock::now() - start, 500ms);
    EXPECT_EQ(third.reply.status(), msg::BUSY);
    EXPECT_EQ(third.reply.server_id(), "");
    EXPECT_EQ(third.reply.message().rfind("not sent: 2 requests of this client wait for replies (max_in_flight)", 0), 0u)
        << third.reply.message();
    EXPECT_EQ(transport->written(), 2);  // the third never reached the writer
    for (auto* f : {&first, &second}) {  // the waiting ones end as timeouts, said as such
        const lit::InferResult r = f->get();
        EXPECT_EQ(r.reply.status(), msg::DEADLINE_EXCEEDED);
        EXPECT_EQ(r.reply.message().rfind("no reply from s within 1500 ms", 0), 0u) << r.reply.message();
    }
    auto fourth = client.infer_async(observation());  // with room again, sent
    EXPECT_TRUE(transport->eventually_written(3));
}

// a replica that let an attempt time out is chosen last until its next status (it never sends one here): the
// requests after it all go to the other, where the rotation over equal replicas would send every other one back
TEST(Client, AReplicaThatTimedOutIsChosenLastUntilItsNextStatus) {
    auto transport = std::make_shared<PlayedTransport>(true, std::vector<std::string>{"a", "b"});
    lit::ClientOptions o;
    o.participant = transport;
    o.timeout = 300ms;
    o.max_attempts = 1;
    lit::Client client(o);
    const lit::InferResult first = client.infer(observation());
    ASSERT_EQ(first.reply.status(), msg::DEADLINE_EXCEEDED);
    const std::string timed_out = transport->addressed().at(0), other = timed_out == "a" ? "b" : "a";
    std::vector<std::future<lit::InferResult>> next;
    for (int i = 0; i < 4; ++i) next.push_back(client.infer_async(observation()));
    ASSERT_TRUE(transport->eventually_written(5));
    const auto addressed = transport->addressed();
    for (size_t i = 1; i < addressed.size(); ++i) EXPECT_EQ(addressed[i], other) << "request " << i;
}

}  // namespace
