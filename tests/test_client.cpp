// test_client: what lit::Client tells its caller when a request cannot go out, on a transport the test plays (no
// DDS): a writer that refuses, and a server that never answers while the client's max_in_flight bound fills.
#include "lit/client.h"

#include <gtest/gtest.h>

#include <mutex>
#include <thread>

namespace {

using namespace std::chrono_literals;
namespace msg = lit::msg;
namespace wire = lit::wire;

// one server "s" announced on the metadata topic, every endpoint matched; request writes are counted and
// accepted or refused, and nothing ever answers them.
class PlayedTransport : public wire::Participant {
public:
    explicit PlayedTransport(bool accept_writes) : accept_(accept_writes) {}
    wire::Vendor vendor() const override { return wire::Vendor::cyclone; }
    std::unique_ptr<wire::RawWriter> raw_writer(wire::Topic topic) override {
        return std::make_unique<Writer>(*this, topic);
    }
    std::unique_ptr<wire::RawReader> raw_reader(wire::Topic topic, wire::RawCallback on_sample) override {
        if (topic == wire::Topic::metadata) {
            msg::ModelInfo model;
            model.name("tiny");
            msg::Metadata m;
            m.server_id("s");
            m.default_model("tiny");
            m.models({model});
            on_sample(&m);
        }
        return std::make_unique<Reader>();
    }
    int written() const {
        std::lock_guard lock(mutex_);
        return written_;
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
        bool write(const void*) override {
            if (topic != wire::Topic::policy_request) return true;
            std::lock_guard lock(t.mutex_);
            ++t.written_;
            return t.accept_;
        }
        int matched() const override { return 1; }
        void flush(int) override {}
        PlayedTransport& t;
        wire::Topic topic;
    };
    struct Reader : wire::RawReader {
        int matched() const override { return 1; }
    };
    const bool accept_;
    mutable std::mutex mutex_;
    int written_ = 0;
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

}  // namespace
