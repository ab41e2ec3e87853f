// test_server_loopback: lit-server processes and clients on loopback, one DDS domain per test.
// Every reply is compared with the engine run directly on the same observation and seed.
#include "lit/bf16.h"
#include "lit/broker.h"
#include "loopback.h"
#include "registry.h"

#include <cyclone/lit.h>
#include <dds/dds.h>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <atomic>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <thread>

namespace {

using namespace lit::test;
namespace msg = lit::msg;

// ---- request/reply on each vendor pairing ----

struct Pairing {
    Vendor server, client;
    int domain;
};

class RequestReply : public ::testing::TestWithParam<Pairing> {};

TEST_P(RequestReply, RepliesEqualTheEngineAndNameTheVersion) {
    const Pairing p = GetParam();
    Repo repo;
    ServerProcess server(server_args(p.server, p.domain, repo));
    auto co = client_options(p.client, p.domain);
    co.max_attempts = 4;  // retries allowed, so attempts == 1 below says none was needed
    lit::Client client(co);
    ASSERT_TRUE(client.wait_for_server(20s));

    const auto info = client.model_info();  // the metadata handshake
    ASSERT_TRUE(info);
    EXPECT_EQ(info->name(), "tiny");
    EXPECT_EQ(info->version(), repo.version);
    EXPECT_EQ(info->horizon(), 4u);
    EXPECT_EQ(info->state_dim(), 8u);
    EXPECT_EQ(info->cameras(), (std::vector<std::string>{"agentview", "wrist"}));

    for (unsigned seed = 1; seed <= 3; ++seed) {
        const Obs o = make_obs(seed);
        EXPECT_EQ(client.check(o.obs), "");
        const auto r = client.infer(o.obs);
        expect_same_chunk(r.reply, repo.policy->infer(o.obs));
        EXPECT_EQ(r.reply.version(), repo.version);
        EXPECT_EQ(r.reply.model(), "tiny");
        EXPECT_EQ(r.reply.timings().batch_size(), 1u);
        EXPECT_EQ(r.attempts, 1);
        // "place the cube on the plate": 'on' is not in the vocabulary; an OK reply says so in its message
        const std::string warning = seed % 2 ? "" : "1 instruction word not in the model's vocabulary, read as <unk>: 'on'";
        EXPECT_EQ(r.reply.message(), warning);
    }
    // large samples cross too: two 256x256 raw images, a 393 KB request
    const Obs big = make_obs(7, 256);
    const auto r = client.infer(big.obs);
    expect_same_chunk(r.reply, repo.policy->infer(big.obs));
    Obs bad = make_obs(9);
    bad.obs.state.pop_back();
    EXPECT_NE(client.check(bad.obs).find("state has 7 values"), std::string::npos);
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

INSTANTIATE_TEST_SUITE_P(Vendors, RequestReply,
                         ::testing::Values(Pairing{Vendor::fastdds, Vendor::fastdds, 120},
                                           Pairing{Vendor::cyclone, Vendor::cyclone, 121},
                                           Pairing{Vendor::fastdds, Vendor::cyclone, 122},
                                           Pairing{Vendor::cyclone, Vendor::fastdds, 123}),
                         [](const auto& info) {
                             return vendor_name(info.param.server) + "_server_" + vendor_name(info.param.client) +
                                    "_client";
                         });

// the shipped config's `precision: auto` serves bf16 where the CPU has it: what a robot gets is then the engine's
// bf16 chunk (batched with others: within 1e-4), not the fp32 one, on both vendors
TEST(Server, Bf16ServesTheEnginesBf16Chunks) {
    if (const std::string why = lit::bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    Repo repo;
    const auto bf16 = lit::Policy::load(repo.path, {}, lit::CheckpointStorage::mapped, lit::Precision::bf16);
    for (const Vendor v : {Vendor::fastdds, Vendor::cyclone}) {
        SCOPED_TRACE(vendor_name(v));
        const int domain = v == Vendor::fastdds ? 141 : 142;
        ServerProcess server(server_args(v, domain, repo, {"--set", "models.precision=auto"}));
        lit::Client client(client_options(v, domain));
        ASSERT_TRUE(client.wait_for_server(20s));
        float furthest_from_fp32 = 0;
        for (unsigned seed = 1; seed <= 4; ++seed) {
            const Obs o = make_obs(seed);
            const auto r = client.infer(o.obs);
            expect_same_chunk(r.reply, bf16->infer(o.obs));
            const lit::ActionChunk fp32 = repo.policy->infer(o.obs);
            for (size_t i = 0; i < fp32.actions.size(); ++i)
                furthest_from_fp32 = std::max(furthest_from_fp32, std::abs(r.reply.actions()[i] - fp32.actions[i]));
        }
        // and it is bf16 indeed: farther from the fp32 chunk than the batching tolerance
        EXPECT_GT(furthest_from_fp32, 1e-4f);
        EXPECT_EQ(server.stop(SIGTERM), 0);
    }
}

// ---- concurrency and batching ----

TEST(Server, ThirtyTwoConcurrentClientsEachGetTheirOwnReply) {
    constexpr int domain = 124, n_clients = 32, per_client = 3;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "8", "--max-queue-delay-us", "5000"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    std::vector<std::unique_ptr<lit::Client>> clients;
    for (int c = 0; c < n_clients; ++c) {
        auto o = client_options(Vendor::cyclone, domain);
        o.participant = dds;
        clients.push_back(std::make_unique<lit::Client>(o));
    }
    for (auto& c : clients) ASSERT_TRUE(c->wait_for_server(20s));

    std::vector<Obs> obs;
    std::vector<lit::ActionChunk> want;
    for (int i = 0; i < n_clients * per_client; ++i) {
        obs.push_back(make_obs(unsigned(i)));
        want.push_back(repo.policy->infer(obs.back().obs));
    }
    std::vector<msg::Reply> got(obs.size());
    std::vector<std::thread> threads;
    for (int c = 0; c < n_clients; ++c)
        threads.emplace_back([&, c] {
            for (int k = 0; k < per_client; ++k) got[size_t(c * per_client + k)] = clients[size_t(c)]->infer(obs[size_t(c * per_client + k)].obs).reply;
        });
    for (auto& t : threads) t.join();
    uint32_t largest = 0;
    for (size_t i = 0; i < got.size(); ++i) {
        SCOPED_TRACE("request " + std::to_string(i));
        expect_same_chunk(got[i], want[i]);
        EXPECT_EQ(got[i].client_id(), clients[i / per_client]->id());
        largest = std::max(largest, got[i].timings().batch_size());
    }
    EXPECT_GT(largest, 1u);  // 32 clients at once share batches
}

TEST(Server, BatchesFormAcrossClients) {
    constexpr int domain = 125;
    Repo repo;
    // a batch can only go full: the delay is far longer than the test
    ServerProcess server(server_args(Vendor::cyclone, domain, repo, {"--max-batch-size", "4", "--max-queue-delay-us", "60000000"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::fastdds, domain));
    std::vector<std::unique_ptr<lit::Client>> clients;
    for (int c = 0; c < 4; ++c) {
        auto o = client_options(Vendor::fastdds, domain, 30000ms);
        o.participant = dds;
        clients.push_back(std::make_unique<lit::Client>(o));
        ASSERT_TRUE(clients.back()->wait_for_server(20s));
    }
    std::vector<Obs> obs;
    std::vector<std::future<lit::InferResult>> futures;
    for (int c = 0; c < 4; ++c) obs.push_back(make_obs(unsigned(40 + c)));
    for (int c = 0; c < 4; ++c) futures.push_back(clients[size_t(c)]->infer_async(obs[size_t(c)].obs));
    for (int c = 0; c < 4; ++c) {
        const auto r = futures[size_t(c)].get();
        expect_same_chunk(r.reply, repo.policy->infer(obs[size_t(c)].obs));
        EXPECT_EQ(r.reply.timings().batch_size(), 4u);
    }
}

// ---- hot swap ----

TEST(Server, HotSwapUnderLoadDropsNothing) {
    constexpr int domain = 126, n_threads = 6;
    Repo repo;
    const std::string v3_path = repo.dir.file("outside.bin");
    lit::write_random_checkpoint(v3_path, tiny_config(), vocab, 3);
    std::map<std::string, std::shared_ptr<const lit::Policy>> engines = {{repo.version, repo.policy},
                                                                         {lit::server::content_hash(v3_path), lit::Policy::load(v3_path)}};
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--watch", "--max-batch-size", "4", "--max-queue-delay-us", "500"}));
    lit::Client admin(client_options(Vendor::fastdds, domain));
    ASSERT_TRUE(admin.wait_for_server(20s));

    struct Seen {
        std::string version;
        unsigned seed;
        msg::Reply reply;
        int attempts;
    };
    std::vector<std::vector<Seen>> seen(n_threads);
    std::atomic<int> total{0}, started{0}, lost{0};
    ThreadGroup group;  // an assertion below must not leave the threads running on this frame
    for (int t = 0; t < n_threads; ++t)
        group.add([&, t] {
            auto co = client_options(t % 2 ? Vendor::cyclone : Vendor::fastdds, domain);
            co.max_attempts = 4;  // a request dropped in the swap would be retried: attempts == 1 below says none was
            lit::Client c(co);
            if (!c.wait_for_server(20s)) {
                ++lost;
                return;
            }
            ++started;
            // no request budget: a fast machine would spend it before the swaps (CI did); they send until stopped
            for (int i = 0; !group.stop; ++i) {
                const unsigned seed = unsigned(t * 1000000 + i);
                const Obs o = make_obs(seed);
                auto r = c.infer(o.obs);
                seen[size_t(t)].push_back({r.reply.version(), seed, r.reply, r.attempts});
                ++total;
            }
        });
    auto wait_total = [&](int n) {
        for (int i = 0; i < 2000 && total < n; ++i) std::this_thread::sleep_for(10ms);
        return total >= n;
    };
    // every client is sending before the first swap
    for (int i = 0; i < 3000 && started + lost < n_threads; ++i) std::this_thread::sleep_for(10ms);
    ASSERT_EQ(lost, 0);
    ASSERT_TRUE(wait_total(total + 30));
    // swap 1: the watched repository file changes (written atomically)
    lit::write_random_checkpoint(repo.path, tiny_config(), vocab, 2);
    const std::string v2 = lit::server::content_hash(repo.path);
    engines[v2] = lit::Policy::load(repo.path);
    auto wait_version = [&](const std::string& v) {
        for (int i = 0; i < 2000; ++i) {
            for (const auto& m : admin.control(msg::LIST, "", "", 2000ms))
                if (!m.models().empty() && m.models()[0].version() == v) return true;
            std::this_thread::sleep_for(10ms);
        }
        return false;
    };
    ASSERT_TRUE(wait_version(v2));
    ASSERT_TRUE(wait_total(total + 30));
    // swap 2: a control command
    const auto replies = admin.control(msg::LOAD, "tiny", v3_path, 10000ms);
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].status(), msg::OK) << replies[0].message();
    ASSERT_TRUE(wait_total(total + 30));
    group.join();

    std::set<std::string> versions;
    for (const auto& per_thread : seen) {
        ASSERT_FALSE(per_thread.empty());
        std::vector<std::string> order;  // a thread never goes back to an older version
        for (const auto& s : per_thread) {
            ASSERT_EQ(s.reply.status(), msg::OK) << s.reply.message();
            EXPECT_EQ(s.attempts, 1);  // nothing was dropped and retried
            ASSERT_TRUE(engines.count(s.version)) << "unknown version " << s.version;
            expect_same_chunk(s.reply, engines[s.version]->infer(make_obs(s.seed).obs));
            if (order.empty() || order.back() != s.version) order.push_back(s.version);
            versions.insert(s.version);
        }
        EXPECT_EQ(std::set<std::string>(order.begin(), order.end()).size(), order.size()) << "version went back";
    }
    EXPECT_EQ(versions.size(), 3u);  // v1, then the watched file's v2, then the commanded v3
}

TEST(Server, BadCheckpointIsRefusedWhileServing) {
    constexpr int domain = 127;
    Repo repo;
    ServerProcess server(server_args(Vendor::cyclone, domain, repo));
    lit::Client client(client_options(Vendor::cyclone, domain));
    ASSERT_TRUE(client.wait_for_server(20s));
    const std::string bad = repo.dir.file("bad.bin");
    std::ofstream(bad) << "this is not a safetensors file";
    auto replies = client.control(msg::LOAD, "tiny", bad, 10000ms);
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].status(), msg::INVALID_ARGUMENT);
    EXPECT_NE(replies[0].message().find("old version keeps serving"), std::string::npos) << replies[0].message();
    ASSERT_EQ(replies[0].models().size(), 1u);
    EXPECT_EQ(replies[0].models()[0].version(), repo.version);
    const Obs o = make_obs(1);
    const auto r = client.infer(o.obs);
    expect_same_chunk(r.reply, repo.policy->infer(o.obs));
    EXPECT_EQ(r.reply.version(), repo.version);
    // broken files in the watched repository: test_faults.cpp, CorruptCheckpointInTheWatchedRepository
}

// lit-admin (and any control client) loads only from inside the repository; the watch serves no link out of it
TEST(Server, ControlLoadsOnlyFromInsideTheRepository) {
    constexpr int domain = 160;
    Repo repo;
    // next to the repository, sharing its name as a prefix
    const std::string outside = repo.dir.str() + "-outside.safetensors";
    lit::write_random_checkpoint(outside, tiny_config(), vocab, 2);
    struct Remove {
        std::string path;
        ~Remove() { fs::remove(path); }
    } remove_outside{outside};
    fs::create_symlink(outside, repo.dir.file("escape.safetensors"));
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    lit::Client client(client_options(Vendor::cyclone, domain));
    ASSERT_TRUE(client.wait_for_server(20s));

    const std::string admin = std::string(LIT_ADMIN_BIN) + " --vendor cyclone --domain " + std::to_string(domain);
    for (const std::string& args : {"load tiny --path ../" + fs::path(outside).filename().string(), "load tiny --path " + outside,
                                    std::string("load tiny --path escape.safetensors")}) {
        const auto [rc, out] = run_tool(admin + " " + args);
        EXPECT_EQ(rc, 2) << args << ": " << out;
        EXPECT_NE(out.find("INVALID_ARGUMENT - refused, the old version keeps serving"), std::string::npos) << out;
        EXPECT_NE(out.find("outside the repository"), std::string::npos) << out;
        if (args.find("escape") == std::string::npos) {  // the message says how to serve such a file
            EXPECT_NE(out.find("copy it in under the model's name first"), std::string::npos) << out;
        }
    }
    const auto [rc, out] = run_tool(admin + " load ../tiny --path tiny.safetensors");
    EXPECT_EQ(rc, 2) << out;
    EXPECT_NE(out.find("model name"), std::string::npos) << out;

    // the startup scan refused the link too; the old version serves throughout
    const auto models = client.control(msg::LIST, "", "", 10000ms);
    ASSERT_EQ(models.size(), 1u);
    ASSERT_EQ(models[0].models().size(), 1u);
    EXPECT_EQ(models[0].models()[0].name(), "tiny");
    const Obs o = make_obs(1);
    const auto r = client.infer(o.obs);
    expect_same_chunk(r.reply, repo.policy->infer(o.obs));
    EXPECT_EQ(r.reply.version(), repo.version);

    // another model's file of the repository is not loaded under this name: it would be served twice
    lit::write_random_checkpoint(repo.dir.file("other.safetensors.part"), tiny_config(), vocab, 4);
    fs::rename(repo.dir.file("other.safetensors.part"), repo.dir.file("other.safetensors"));
    const auto twice = client.control(msg::LOAD, "tiny", "other.safetensors", 10000ms);
    ASSERT_EQ(twice.size(), 1u);
    EXPECT_EQ(twice[0].status(), msg::INVALID_ARGUMENT);
    EXPECT_NE(twice[0].message().find("served by the repository as model 'other'"), std::string::npos)
        << twice[0].message();

    // a file inside, named relative to the repository, is loaded
    lit::write_random_checkpoint(repo.dir.file("v2.bin"), tiny_config(), vocab, 3);
    const auto swapped = client.control(msg::LOAD, "tiny", "v2.bin", 10000ms);
    ASSERT_EQ(swapped.size(), 1u);
    EXPECT_EQ(swapped[0].status(), msg::OK) << swapped[0].message();
    const auto& served = swapped[0].models();  // "other" is served too now, by the repository's watch
    const auto tiny = std::find_if(served.begin(), served.end(), [](const auto& m) { return m.name() == "tiny"; });
    ASSERT_NE(tiny, served.end());
    EXPECT_EQ(tiny->version(), lit::server::content_hash(repo.dir.file("v2.bin")));
}

// ---- error statuses ----

TEST(Server, EveryBadRequestGetsItsOwnError) {
    constexpr int domain = 128;
    Repo repo;
    // batches of two only, so the good and the undecodable request below share one
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "2", "--max-queue-delay-us", "60000000"}));
    lit::Client client(client_options(Vendor::fastdds, domain, 30000ms));
    ASSERT_TRUE(client.wait_for_server(20s));
    auto expect_error = [&](const Obs& o, msg::StatusCode code, const std::string& words) {
        const auto r = client.infer(o.obs);
        EXPECT_EQ(r.reply.status(), code) << r.reply.message();
        EXPECT_NE(r.reply.message().find(words), std::string::npos) << r.reply.message();
    };
    {
        Obs o = make_obs(1);
        o.obs.images.pop_back();
        expect_error(o, msg::INVALID_ARGUMENT, "camera 'wrist' is missing");
    }
    {
        Obs o = make_obs(2);
        o.obs.images[1].camera = "top";
        expect_error(o, msg::INVALID_ARGUMENT, "unknown camera 'top' (the model's cameras: agentview, wrist)");
    }
    {
        Obs o = make_obs(3);
        o.obs.state.resize(3);
        expect_error(o, msg::INVALID_ARGUMENT, "state has 3 values, expected 8");
    }
    {
        Obs o = make_obs(4);
        o.obs.images[0].width = 15;
        expect_error(o, msg::INVALID_ARGUMENT, "15x16 needs 720 bytes, got 768");
    }
    {
        Obs o = make_obs(5);
        o.obs.instruction = "";
        expect_error(o, msg::INVALID_ARGUMENT, "instruction is empty");
    }
    {
        lit::ClientOptions opt = client_options(Vendor::fastdds, domain);
        opt.model = "nope";
        lit::Client other(opt);
        ASSERT_TRUE(other.wait_for_server(20s));
        const Obs o = make_obs(6);
        const auto r = other.infer(o.obs);
        EXPECT_EQ(r.reply.status(), msg::UNKNOWN_MODEL);
        EXPECT_NE(r.reply.message().find("unknown model 'nope' (serving: tiny)"), std::string::npos) << r.reply.message();
    }
    // an undecodable PNG passes the cheap checks and is refused when prepared, between two good requests that
    // then make a batch of two without it
    Obs good = make_obs(7), bad = make_obs(8), good2 = make_obs(9);
    const std::vector<uint8_t> junk = {0x89, 'P', 'N', 'G', 1, 2, 3};
    bad.obs.images[0] = {"agentview", lit::ImageEncoding::png, 0, 0, junk};
    auto fg = client.infer_async(good.obs);
    auto fb = client.infer_async(bad.obs);
    auto fg2 = client.infer_async(good2.obs);
    const auto rb = fb.get(), rg = fg.get(), rg2 = fg2.get();
    EXPECT_EQ(rb.reply.status(), msg::INVALID_ARGUMENT);
    EXPECT_NE(rb.reply.message().find("agentview"), std::string::npos) << rb.reply.message();
    expect_same_chunk(rg.reply, repo.policy->infer(good.obs));
    expect_same_chunk(rg2.reply, repo.policy->infer(good2.obs));
    EXPECT_EQ(rg.reply.timings().batch_size(), 2u);
    EXPECT_EQ(rg2.reply.timings().batch_size(), 2u);
    // a finite state far beyond the checkpoint's statistics is refused naming it, and the two good requests around
    // it make their batch; it used to be computed, and answered OK with NaN actions
    Obs good3 = make_obs(10), huge = make_obs(11), good4 = make_obs(12);
    huge.obs.state[2] = 3e38f;
    auto f3 = client.infer_async(good3.obs);
    auto fh = client.infer_async(huge.obs);
    auto f4 = client.infer_async(good4.obs);
    const auto rh = fh.get(), r3 = f3.get(), r4 = f4.get();
    EXPECT_EQ(rh.reply.status(), msg::INVALID_ARGUMENT);
    EXPECT_NE(rh.reply.message().find("state[2] = 3e+38"), std::string::npos) << rh.reply.message();
    expect_same_chunk(r3.reply, repo.policy->infer(good3.obs));
    expect_same_chunk(r4.reply, repo.policy->infer(good4.obs));
    EXPECT_EQ(r3.reply.timings().batch_size(), 2u);
}

TEST(Server, BusyDeadlineExceededAndGracefulDrain) {
    constexpr int domain = 129;
    Repo repo;
    // nothing runs before SIGTERM: batches of 64 with a minute of delay; three requests fit in the queue
    ServerProcess server(server_args(Vendor::fastdds, domain, repo,
                                     {"--max-batch-size", "64", "--max-queue-delay-us", "60000000", "--max-queue-size", "3"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    lit::ClientOptions co = client_options(Vendor::cyclone, domain);
    co.participant = dds;
    lit::Client handshake(co);
    ASSERT_TRUE(handshake.wait_for_server(20s));
    RawPeer peer(dds);
    ASSERT_TRUE(peer.matched());

    const Obs a = make_obs(1), b = make_obs(2), c = make_obs(3);
    peer.send(1, a);
    peer.send(2, b);
    peer.send(3, c, lit::wire::now_ns() + 2'000'000'000);  // expires in the queue after 2 s
    peer.send(4, c);                                      // the queue holds 3: BUSY
    peer.send(5, c, lit::wire::now_ns() - 1'000'000);     // already past at arrival
    const auto busy = peer.wait(4), late = peer.wait(5), expired = peer.wait(3);
    ASSERT_TRUE(busy && late && expired);
    EXPECT_EQ(busy->status(), msg::BUSY);
    EXPECT_NE(busy->message().find("queue full"), std::string::npos) << busy->message();
    EXPECT_EQ(late->status(), msg::DEADLINE_EXCEEDED);
    EXPECT_NE(late->message().find("before arrival"), std::string::npos) << late->message();
    EXPECT_EQ(expired->status(), msg::DEADLINE_EXCEEDED);
    EXPECT_NE(expired->message().find("in the queue"), std::string::npos) << expired->message();
    EXPECT_TRUE(expired->actions().empty());  // not computed

    // SIGTERM: the queued requests are finished, then the server exits cleanly
    std::thread term([&] { EXPECT_EQ(server.stop(SIGTERM), 0); });
    const auto ra = peer.wait(1), rb = peer.wait(2);
    term.join();
    ASSERT_TRUE(ra && rb);
    expect_same_chunk(*ra, repo.policy->infer(a.obs));
    expect_same_chunk(*rb, repo.policy->infer(b.obs));
    EXPECT_EQ(ra->timings().batch_size(), 2u);
}

TEST(Server, ReplicasShareTheLoad) {
    constexpr int domain = 131;
    Repo repo;
    ServerProcess a(server_args(Vendor::fastdds, domain, repo, {"--server-id", "replica-a"}));
    ServerProcess b(server_args(Vendor::cyclone, domain, repo, {"--server-id", "replica-b"}));
    lit::Client client(client_options(Vendor::cyclone, domain));
    ASSERT_TRUE(client.wait_for_server(20s, 2));
    EXPECT_EQ(client.servers(), (std::vector<std::string>{"replica-a", "replica-b"}));
    std::map<std::string, int> answered;
    for (unsigned i = 0; i < 8; ++i) {
        const Obs o = make_obs(i);
        const auto r = client.infer(o.obs);
        expect_same_chunk(r.reply, repo.policy->infer(o.obs));
        ++answered[r.reply.server_id()];
    }
    EXPECT_EQ(answered.size(), 2u);  // equally idle replicas take turns
    // only the addressed replica computes: the two status counts add up to the 8 requests
    auto ok_count = [&](const std::string& id) {
        const auto st = client.status(id);
        return st && !st->counts().empty() ? st->counts()[msg::OK] : 0;
    };
    for (int i = 0; i < 500 && ok_count("replica-a") + ok_count("replica-b") < 8; ++i) std::this_thread::sleep_for(10ms);
    EXPECT_EQ(ok_count("replica-a"), uint64_t(answered["replica-a"]));
    EXPECT_EQ(ok_count("replica-b"), uint64_t(answered["replica-b"]));
}

// a Cyclone client that leaves disposes its endpoints; with the shipped Cyclone configs (GenerateKeyhash) the
// disposes carry a key hash that a Fast DDS server reads, so it logs nothing. It used to log "Received change
// with no Key" and "Ignoring Serialized Payload for too large key-only data" for each endpoint.
TEST(Server, ACycloneClientLeavingAFastDdsServerLogsNoWarning) {
    constexpr int domain = 225;
    Repo repo;
    TempDir logs;
    const std::string log = logs.file("server.log");
    std::string command = "exec " LIT_SERVER_BIN;
    for (const auto& a : server_args(Vendor::fastdds, domain, repo, {"--http-port", "0", "--set", "models.precision=fp32"})) command += " '" + a + "'";
    ServerProcess server({"-c", command + " > " + log + " 2>&1"}, "/bin/sh");
    for (int i = 0; i < 2; ++i) {
        lit::Client client(client_options(Vendor::cyclone, domain));
        ASSERT_TRUE(client.wait_for_server(20s));
        const Obs o = make_obs(unsigned(i));
        expect_same_chunk(client.infer(o.obs).reply, repo.policy->infer(o.obs));
    }
    std::this_thread::sleep_for(2s);  // the disposes arrive
    EXPECT_EQ(server.stop(SIGTERM), 0);
    std::ifstream in(log);
    const std::string text{std::istreambuf_iterator<char>(in), {}};
    EXPECT_EQ(text.find("fastdds ["), std::string::npos) << text;  // the server's own lines are its business
}

// the servers whose metadata a robot's own Cyclone reader holds, with the QoS docs/serving.md prescribes (reliable,
// transient-local, keep-last 1), read when the robot gets to it rather than as each sample arrives
std::set<std::string> metadata_in_history(int domain, std::chrono::milliseconds after) {
    const std::string config = "file://" LIT_SOURCE_DIR "/configs/qos/cyclone_loopback.xml";
    dds_create_domain(dds_domainid_t(domain), config.c_str());  // or already made by an earlier participant
    const dds_entity_t p = dds_create_participant(dds_domainid_t(domain), nullptr, nullptr);
    const dds_entity_t topic = dds_create_topic(p, &lit_msg_Metadata_desc, "lit/metadata", nullptr, nullptr);
    dds_qos_t* q = dds_create_qos();
    dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
    dds_qset_durability(q, DDS_DURABILITY_TRANSIENT_LOCAL);
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 1);
    const dds_entity_t reader = dds_create_reader(p, topic, q, nullptr);
    dds_delete_qos(q);
    std::this_thread::sleep_for(after);
    std::set<std::string> seen;
    void* samples[8] = {};
    dds_sample_info_t infos[8];
    const int n = dds_take(reader, samples, infos, 8, 8);
    for (int i = 0; i < n; ++i)
        if (infos[i].valid_data) seen.insert(static_cast<const lit_msg_Metadata*>(samples[i])->server_id);
    if (n > 0) dds_return_loan(reader, samples, n);
    dds_delete(p);
    return seen;
}

// the metadata of every replica reaches every new client: each server's sample is its own instance (keyed by
// server_id), so a keep-last-1 reader holds one of each. Unkeyed, it held whichever came last.
TEST(Server, EveryNewClientSeesEveryReplica) {
    constexpr int domain = 221;
    Repo repo;
    ServerProcess a(server_args(Vendor::fastdds, domain, repo, {"--server-id", "replica-a"}));
    ServerProcess b(server_args(Vendor::cyclone, domain, repo, {"--server-id", "replica-b"}));
    {
        lit::Client first(client_options(Vendor::fastdds, domain));  // a Fast DDS keyed reader sees both too
        ASSERT_TRUE(first.wait_for_server(20s, 2));
    }
    for (int join = 0; join < 3; ++join)
        EXPECT_EQ(metadata_in_history(domain, 2000ms), (std::set<std::string>{"replica-a", "replica-b"})) << "join " << join;
}

TEST(Server, BrokerHandsOutTheServersChunkOneTickAtATime) {
    constexpr int domain = 132;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    lit::Client client(client_options(Vendor::fastdds, domain));
    ASSERT_TRUE(client.wait_for_server(20s));
    // no blending here (it is in test_broker): every action is one row of one server chunk
    lit::ActionBroker broker(client, {.replan_threshold = 0.5, .blend = false, .new_weight = 0.7f});
    // tick t's observation has its own seed, so each chunk differs and says which request it answered: a chunk
    // asked for at tick t covers ticks t..t+3, and tick k must get row k - t of the newest chunk merged
    std::vector<Obs> at;
    std::vector<lit::ActionChunk> want;
    for (unsigned t = 0; t < 12; ++t) {
        at.push_back(make_obs(3));
        at.back().obs.seed = 5000 + t;
        want.push_back(repo.policy->infer(at.back().obs));
    }
    int newest = 0;  // the tick whose chunk the last action came from: never goes back
    for (int tick = 0; tick < 12; ++tick) {
        const auto a = broker.next(at[size_t(tick)].obs, 20s);
        ASSERT_TRUE(a) << broker.last_error();
        ASSERT_EQ(a->size(), 7u);
        int from = -1;
        for (int t = std::max(newest, tick - 3); t <= tick && from < 0; ++t) {
            bool same = true;
            for (size_t j = 0; j < 7; ++j) same &= std::abs((*a)[j] - want[size_t(t)].actions[size_t(tick - t) * 7 + j]) < 1e-4f;
            if (same) from = t;
        }
        ASSERT_GE(from, 0) << "tick " << tick << ": not row tick - t of a chunk asked for at a tick t since the last one used";
        if (tick < 3) EXPECT_EQ(from, 0) << "tick " << tick << ": before any newer chunk can be merged";
        newest = from;
    }
    EXPECT_GT(newest, 0);  // later chunks were merged
    EXPECT_EQ(broker.tick(), 12u);
}

// ---- tools ----

TEST(Tools, LitLoadLitClientAndLitAdminAgainstAServer) {
    constexpr int domain = 133;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    const std::string dds = " --vendor cyclone --domain " + std::to_string(domain);
    const std::string json = repo.dir.file("load.json"), csv = repo.dir.file("load.csv");
    // bounded by count: 20 requests per step, whatever the time
    const std::string load = std::string(LIT_LOAD_BIN) + dds + " --concurrency 1,4 --duration-s 60 --warmup-s 0" +
                             " --max-requests 20 --json " + json + " --csv " + csv + " > /dev/null";
    ASSERT_EQ(std::system(load.c_str()), 0);
    const auto steps = nlohmann::json::parse(std::ifstream(json));
    ASSERT_EQ(steps.size(), 2u);
    for (const auto& s : steps) {
        EXPECT_EQ(s["requests"], 20);
        EXPECT_EQ(s["status"]["OK"], 20);
        EXPECT_EQ(s["no_reply"], 0);
        EXPECT_GT(s["start_unix_s"].get<double>(), 1.6e9);
        EXPECT_GT(s["p99_ms"].get<double>(), 0.0);
        EXPECT_GE(s["p99_ms"].get<double>(), s["p50_ms"].get<double>());
        EXPECT_EQ(s["versions"], nlohmann::json({{"tiny@" + repo.version, 20}}));  // who answered, per version
        // the slowest 1% (of 20: the slowest one, or the few tied with it) split into queue, engine and the rest;
        // the parts add up to their mean latency, which is at least the p99
        const auto& tail = s["p99_tail"];
        EXPECT_GE(tail["requests"].get<double>(), 1.0);
        EXPECT_GE(tail["queue_ms"].get<double>(), 0.0);
        EXPECT_GT(tail["engine_ms"].get<double>(), 0.0);
        EXPECT_GE(tail["batch_size"].get<double>(), 1.0);
        const double tail_latency =
            tail["queue_ms"].get<double>() + tail["engine_ms"].get<double>() + tail["other_ms"].get<double>();
        EXPECT_GE(tail_latency, s["p99_ms"].get<double>() - 1e-9);
        EXPECT_GT(tail_latency, s["mean_ms"].get<double>());
    }
    std::ifstream in(csv);
    std::string header, line;
    std::getline(in, header);
    EXPECT_EQ(header.rfind("label,mode,load,requests,throughput_rps,p50_ms", 0), 0u);
    int rows = 0;
    while (std::getline(in, line)) ++rows;
    EXPECT_EQ(rows, 2);

    const std::string client = std::string(LIT_CLIENT_BIN) + dds +
                               " --image agentview=examples/obs/agentview.png --image wrist=examples/obs/wrist.png" +
                               " --instruction 'pick up the red cube' --state 0,0,0,0,0,0,0,0 > /dev/null";
    EXPECT_EQ(std::system(client.c_str()), 0);
    const std::string bad_client = std::string(LIT_CLIENT_BIN) + dds + " --image agentview=examples/obs/agentview.png" +
                                   " --instruction 'pick up' --state 0,0 > /dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(bad_client.c_str())), 2);  // refused before sending

    const std::string admin = std::string(LIT_ADMIN_BIN) + dds;
    EXPECT_EQ(std::system((admin + " list > /dev/null").c_str()), 0);
    EXPECT_EQ(WEXITSTATUS(std::system((admin + " load tiny --path /nonexistent > /dev/null").c_str())), 2);
    EXPECT_EQ(std::system((admin + " unload tiny > /dev/null").c_str()), 0);
}

// lit-load over openpi's WebSocket protocol: one connection per closed-loop thread, every reply counted
TEST(Tools, LitLoadOverOpenpi) {
    constexpr int domain = 135;
    Repo repo;
    const int port = free_port();
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--websocket-port", std::to_string(port)}));
    const std::string json = repo.dir.file("load.json");
    const std::string load = std::string(LIT_LOAD_BIN) + " --openpi ws://127.0.0.1:" + std::to_string(port) +
                             " --concurrency 1,4 --duration-s 60 --warmup-s 0 --max-requests 20 --wait-ms 30000 --json " +
                             json + " > /dev/null";
    ASSERT_EQ(std::system(load.c_str()), 0);
    const auto steps = nlohmann::json::parse(std::ifstream(json));
    ASSERT_EQ(steps.size(), 2u);
    for (const auto& s : steps) {
        EXPECT_EQ(s["requests"], 20);
        EXPECT_EQ(s["status"]["OK"], 20);
        EXPECT_EQ(s["versions"], nlohmann::json({{"tiny@" + repo.version, 20}}));
        EXPECT_EQ(s["servers"].size(), 1u);  // replies name the server that answered
    }
    // open loop is DDS only: openpi clients wait for each reply
    EXPECT_NE(WEXITSTATUS(std::system((std::string(LIT_LOAD_BIN) + " --openpi ws://127.0.0.1:" + std::to_string(port) +
                                       " --rate 10 > /dev/null 2>&1").c_str())), 0);
}

// lit-echo answers at once with an empty OK reply: lit-load on the other vendor sees every request answered by it
TEST(Tools, LitEchoAnswersEveryRequestWithoutAModel) {
    constexpr int domain = 136;
    ServerProcess echo({"--vendor", "cyclone", "--domain", std::to_string(domain)}, LIT_ECHO_BIN);
    TempDir dir;
    const std::string json = dir.file("load.json");
    const std::string load = std::string(LIT_LOAD_BIN) + " --vendor fastdds --domain " + std::to_string(domain) +
                             " --concurrency 1,4 --duration-s 60 --warmup-s 0 --max-requests 20 --json " + json +
                             " > /dev/null";
    ASSERT_EQ(std::system(load.c_str()), 0);
    const auto steps = nlohmann::json::parse(std::ifstream(json));
    ASSERT_EQ(steps.size(), 2u);
    for (const auto& s : steps) {
        EXPECT_EQ(s["requests"], 20);
        EXPECT_EQ(s["status"]["OK"], 20);
        EXPECT_EQ(s["no_reply"], 0);
        EXPECT_EQ(s["versions"], nlohmann::json({{"echo@none", 20}}));
        ASSERT_EQ(s["servers"].size(), 1u);
        EXPECT_EQ(s["servers"].begin().key().rfind("echo-", 0), 0u) << s["servers"].dump();
    }
    EXPECT_EQ(echo.stop(SIGTERM), 0);  // a clean exit on SIGTERM, as lit-server's
}

// lit-load --robots: the load comes from that many clients (their own writers and readers), every one of them
// used: closed loop on one shared participant, open loop with a participant each; lit-echo counts requests per
// client id
TEST(Tools, LitLoadRobotsAreSeparateClients) {
    constexpr int domain = 153;
    for (const bool open_loop : {false, true}) {
        SCOPED_TRACE(open_loop ? "open loop, a participant per robot" : "closed loop, one participant");
        TempDir dir;
        const std::string summary = dir.file("echoed.json"), json = dir.file("load.json");
        ServerProcess echo({"--vendor", "cyclone", "--domain", std::to_string(domain), "--summary", summary}, LIT_ECHO_BIN);
        const std::string load = std::string(LIT_LOAD_BIN) + " --vendor cyclone --domain " + std::to_string(domain) +
                                 " --robots 3" + (open_loop ? " --participant-per-robot --rate 150" : " --concurrency 3") +
                                 " --duration-s 1 --warmup-s 0 --json " + json + " > /dev/null";
        ASSERT_EQ(std::system(load.c_str()), 0);
        ASSERT_EQ(echo.stop(SIGTERM), 0);
        const auto steps = nlohmann::json::parse(std::ifstream(json));
        ASSERT_EQ(steps.size(), 1u);
        const auto& step = steps[0];
        EXPECT_EQ(step["robots"], 3);
        EXPECT_EQ(step["participant_per_robot"], open_loop);
        EXPECT_EQ(step["status"]["OK"], step["requests"]);
        const uint64_t sent = step["requests"].get<uint64_t>();
        EXPECT_GT(sent, 60u);
        const auto echoed = nlohmann::json::parse(std::ifstream(summary));
        // and each robot's wait_for_server pinged the responder (an empty request) before the load, one ping a
        // robot unless a ping went unanswered and was sent again
        EXPECT_GE(echoed["requests"].get<uint64_t>(), sent + 3);
        EXPECT_LE(echoed["requests"].get<uint64_t>(), sent + 9);
        ASSERT_EQ(echoed["clients"].size(), 3u) << echoed.dump();
        for (const auto& [client, n] : echoed["clients"].items()) EXPECT_GT(n.get<uint64_t>(), 10u) << client;
    }
}

// ---- failure and recovery ----

TEST(Server, ClientsRecoverWhenTheServerIsKilledAndRestarted) {
    constexpr int domain = 130;
    Repo repo;
    lit::ClientOptions co = client_options(Vendor::cyclone, domain, 1000ms);
    co.max_attempts = 30;
    co.backoff = 50ms;
    lit::Client client(co);
    std::string first_id;
    {
        ServerProcess server(server_args(Vendor::fastdds, domain, repo));
        ASSERT_TRUE(client.wait_for_server(20s));
        const Obs o = make_obs(1);
        const auto r = client.infer(o.obs);
        expect_same_chunk(r.reply, repo.policy->infer(o.obs));
        first_id = r.reply.server_id();
        server.stop(SIGKILL);
    }
    ServerProcess restarted(server_args(Vendor::fastdds, domain, repo));
    const Obs o = make_obs(2);
    const auto r = client.infer(o.obs);  // retries until the new server answers
    expect_same_chunk(r.reply, repo.policy->infer(o.obs));
    EXPECT_NE(r.reply.server_id(), first_id);
    EXPECT_EQ(restarted.stop(SIGTERM), 0);
}

// Found by fuzz_request: fastddsgen's deserialize() lets Fast CDR's BadParamException (a payload whose
// encapsulation header starts with a non-zero byte) escape through take() on the reader's listener
// thread, which terminated lit-server. A peer that writes such payloads on the request topic (a raw
// TopicDataType with the request's type name) must not stop the server: the samples are dropped and
// the next valid request is answered.
class RawBytesType final : public eprosima::fastdds::dds::TopicDataType {
public:
    RawBytesType() {
        setName("lit::msg::Request");
        m_typeSize = 256;
        m_isGetKeyDefined = false;
    }
    bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override {
        const auto& b = *static_cast<std::vector<uint8_t>*>(data);
        std::memcpy(payload->data, b.data(), b.size());
        payload->length = uint32_t(b.size());
        return true;
    }
    bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t*, void*) override { return false; }
    std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
        const auto n = uint32_t(static_cast<std::vector<uint8_t>*>(data)->size());
        return [n] { return n; };
    }
    void* createData() override { return new std::vector<uint8_t>(); }
    void deleteData(void* data) override { delete static_cast<std::vector<uint8_t>*>(data); }
    bool getKey(void*, eprosima::fastrtps::rtps::InstanceHandle_t*, bool) override { return false; }
};

TEST(Server, MalformedPayloadsOnTheRequestTopicDoNotStopIt) {
    namespace dds = eprosima::fastdds::dds;
    constexpr int domain = 134;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    lit::Client client(client_options(Vendor::fastdds, domain, 30000ms));  // loads the loopback profiles
    ASSERT_TRUE(client.wait_for_server(20s));

    auto* factory = dds::DomainParticipantFactory::get_instance();
    dds::DomainParticipant* p = factory->create_participant_with_profile(domain, "lit_participant");
    ASSERT_NE(p, nullptr);
    dds::TypeSupport type(new RawBytesType());
    type->auto_fill_type_information(false);
    type->auto_fill_type_object(false);
    ASSERT_EQ(type.register_type(p), eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK);
    dds::Topic* topic = p->create_topic(lit::wire::topic_name(lit::wire::Topic::policy_request), type.get_type_name(),
                                        dds::TOPIC_QOS_DEFAULT);
    ASSERT_NE(topic, nullptr);
    dds::Publisher* pub = p->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
    dds::DataWriter* w = pub->create_datawriter_with_profile(topic, "policy_request_writer");
    ASSERT_NE(w, nullptr);
    dds::PublicationMatchedStatus matched;
    for (int i = 0; i < 200; ++i) {  // until the server's reader matched
        w->get_publication_matched_status(matched);
        if (matched.current_count > 0) break;
        std::this_thread::sleep_for(50ms);
    }
    ASSERT_GT(matched.current_count, 0) << "the raw writer never matched the server's request reader";
    std::vector<std::vector<uint8_t>> payloads = {
        {0x01, 0x01, 0x00, 0x00, 0x05, 0x00, 0x00, 0x00},  // non-zero first encapsulation byte
        {0xff, 0xff, 0xff, 0xff},
        {0x00, 0x01, 0x00, 0x00, 0xff, 0xff, 0xff, 0xff},  // a 4 GiB client_id in 8 bytes
        {0x00},                                            // shorter than the encapsulation header
    };
    for (auto& b : payloads) ASSERT_TRUE(w->write(&b));
    // reliable QoS: acknowledged means the server's reader received every malformed sample
    ASSERT_EQ(w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(10, 0)),
              eprosima::fastrtps::types::ReturnCode_t::RETCODE_OK);
    std::this_thread::sleep_for(300ms);
    int status = 0;
    EXPECT_EQ(waitpid(server.pid(), &status, WNOHANG), 0) << "lit-server exited, status " << status;

    const Obs o = make_obs(7);
    const auto r = client.infer(o.obs);
    expect_same_chunk(r.reply, repo.policy->infer(o.obs));
    p->delete_contained_entities();
    factory->delete_participant(p);
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

// a resent request id is never computed twice (dedup.h, docs/serving.md "Duplicate request ids"): while its first
// copy waits it is dropped, one reply answering both; after the reply it is answered from that reply whatever it
// carries; an error reply is not remembered, and past the window a resend is computed afresh
TEST(Server, ResentRequestIdsAreNeverComputedTwice) {
    constexpr int domain = 137;
    Repo repo;
    // a lone request waits 300 ms for company: a resend sent right after it finds it still queued
    ServerProcess server(server_args(Vendor::cyclone, domain, repo,
                                     {"--max-queue-delay-us", "300000", "--duplicate-window-ms", "1500"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    RawPeer robot(dds, "dup-robot"), observer(dds, "");
    ASSERT_TRUE(robot.matched() && observer.matched());
    auto replies_to = [&](uint64_t id) {
        std::lock_guard lock(observer.mutex);
        return std::count_if(observer.all.begin(), observer.all.end(),
                             [&](const msg::Reply& r) { return r.client_id() == "dup-robot" && r.request_id() == id; });
    };
    const Obs a = make_obs(3), b = make_obs(4);
    const lit::ActionChunk chunk_a = repo.policy->infer(a.obs), chunk_b = repo.policy->infer(b.obs);

    robot.send(1, a);
    robot.send(1, a);  // while the first copy waits in the queue
    const auto first = robot.wait(1);
    ASSERT_TRUE(first);
    expect_same_chunk(*first, chunk_a);
    EXPECT_EQ(first->timings().batch_size(), 1u);  // computed alone: the resend did not join its batch
    robot.send(2, b);  // replies come in order: a computed resend of 1 would be on the topic before this one
    ASSERT_TRUE(robot.wait(2));
    EXPECT_EQ(replies_to(1), 1);

    robot.send(1, b);  // answered: the first result again, not b's chunk, and not computed
    ASSERT_TRUE(eventually([&] { return replies_to(1) == 2; }, 10000ms));
    const auto again = robot.wait(1);
    expect_same_chunk(*again, chunk_a);
    EXPECT_EQ(again->timings().batch_size(), 0u);
    EXPECT_EQ(again->version(), first->version());

    robot.send(5, a, 0, "no-such-model");  // an error is not a result: the resend is computed
    ASSERT_TRUE(eventually([&] { return replies_to(5) == 1; }, 10000ms));
    EXPECT_EQ(robot.wait(5)->status(), msg::UNKNOWN_MODEL);
    robot.send(5, a);
    ASSERT_TRUE(eventually([&] { return replies_to(5) == 2; }, 10000ms));
    expect_same_chunk(*robot.wait(5), chunk_a);

    std::this_thread::sleep_for(1600ms);  // past the 1.5 s window since request 1 was answered
    robot.send(1, b);
    ASSERT_TRUE(eventually([&] { return replies_to(1) == 3; }, 10000ms));
    expect_same_chunk(*robot.wait(1), chunk_b);
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

}  // namespace
