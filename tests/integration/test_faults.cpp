// test_faults: lit-server on loopback under faults: killed and restarted under load, a client dying mid-request,
// overload far past the queue, broken checkpoints dropped into the watched repository, clients reusing request ids.
// Every OK reply is compared with the engine run directly on what that client sent. Domains 161-165.
#include "loopback.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdlib>
#include <set>

namespace {

using namespace lit::test;
namespace msg = lit::msg;

// OpenMP spinning collapses the engine when the test, its servers and other builds share two cores
[[maybe_unused]] const bool omp_one = setenv("OMP_NUM_THREADS", "1", 1) == 0;

uint64_t ok_count(const lit::Client& c, const std::string& server_id) {
    const auto st = c.status(server_id);
    return st && !st->counts().empty() ? st->counts()[msg::OK] : 0;
}

// n requests one after another, each checked against the engine; their median latency
double median_latency_ms(lit::Client& c, const lit::Policy& engine, unsigned first_seed, int n = 9) {
    std::vector<double> ms;
    for (int i = 0; i < n; ++i) {
        const Obs o = make_obs(first_seed + unsigned(i));
        const auto r = c.infer(o.obs);
        EXPECT_EQ(r.reply.status(), msg::OK) << r.reply.message();
        if (r.ok()) expect_same_chunk(r.reply, engine.infer(o.obs));
        ms.push_back(r.latency_ms);
    }
    std::sort(ms.begin(), ms.end());
    return ms[ms.size() / 2];
}

std::vector<std::string> load_args(Vendor v, int domain, std::vector<std::string> extra) {
    std::vector<std::string> a = {"--vendor",   vendor_name(v), "--domain",  std::to_string(domain),
                                  "--warmup-s", "0",            "--wait-ms", "20000"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
}

TEST(Faults, ServerKilledUnderLoadThenRestartedClientsRecoverWithTheirOwnReplies) {
    constexpr int domain = 161, n_clients = 4;
    Repo repo;
    auto server = std::make_unique<ServerProcess>(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "4"}));
    struct Seen {
        unsigned seed;
        msg::Reply reply;
        std::string client_id;
    };
    struct Tally {
        std::atomic<int> ok_first{0}, failed{0}, ok_restarted{0};
    };
    std::vector<Tally> tally(n_clients);
    std::vector<std::vector<Seen>> seen(n_clients);
    std::vector<std::string> last_error(n_clients);  // each client thread writes only its own
    std::atomic<int> phase{0}, ready{0};  // phase 0: first server, 1: killed, 2: restarted
    ThreadGroup group;
    for (int t = 0; t < n_clients; ++t)
        group.add([&, t] {
            // 1 s per attempt and no retries, so the outage shows as errors
            lit::Client c(client_options(t % 2 ? Vendor::cyclone : Vendor::fastdds, domain, 1000ms));
            if (!c.wait_for_server(20s)) return;
            ++ready;
            for (unsigned i = 0; !group.stop; ++i) {
                const unsigned seed = unsigned(t) * 100000 + i;
                const Obs o = make_obs(seed);
                const int sent_in = phase;
                const auto r = c.infer(o.obs);
                Tally& n = tally[size_t(t)];
                if (!r.ok()) {
                    if (phase == 2) last_error[size_t(t)] = r.reply.message();
                    ++n.failed;
                    std::this_thread::sleep_for(20ms);
                    continue;
                }
                seen[size_t(t)].push_back({seed, r.reply, c.id()});
                if (sent_in == 0) ++n.ok_first;
                if (sent_in == 2) ++n.ok_restarted;
            }
        });
    auto all = [&](std::atomic<int> Tally::*field, int n) {
        return eventually([&] { return std::all_of(tally.begin(), tally.end(), [&](const Tally& x) { return (x.*field) >= n; }); }, 60s);
    };
    ASSERT_TRUE(eventually([&] { return ready == n_clients; }));
    ASSERT_TRUE(all(&Tally::ok_first, 5));
    phase = 1;
    server->stop(SIGKILL);  // with requests in flight from every client
    ASSERT_TRUE(all(&Tally::failed, 1));  // each client sees the outage as timeouts, none hangs
    phase = 2;
    server = std::make_unique<ServerProcess>(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "4"}));
    // the same clients, not restarted, are answered again; when not, say which (vendor, counts, last error)
    const bool recovered = all(&Tally::ok_restarted, 5);
    if (!recovered) group.join();  // the clients stop before their errors are read
    for (int t = 0; t < n_clients && !recovered; ++t)
        ADD_FAILURE() << "client " << t << " (" << (t % 2 ? "cyclone" : "fastdds") << "): ok before the kill "
                      << tally[size_t(t)].ok_first << ", failed " << tally[size_t(t)].failed << ", ok after the restart "
                      << tally[size_t(t)].ok_restarted << "; last error: " << last_error[size_t(t)];
    ASSERT_TRUE(recovered);
    group.join();

    std::set<std::string> servers;
    for (int t = 0; t < n_clients; ++t)
        for (const auto& s : seen[size_t(t)]) {
            SCOPED_TRACE("client " + std::to_string(t) + " seed " + std::to_string(s.seed));
            ASSERT_EQ(s.reply.client_id(), s.client_id);
            expect_same_chunk(s.reply, repo.policy->infer(make_obs(s.seed).obs));  // the answer to this request
            servers.insert(s.reply.server_id());
        }
    EXPECT_EQ(servers.size(), 2u);  // the killed server, then its replacement
}

TEST(Faults, AClientKilledMidRequestDoesNotStallTheServer) {
    constexpr int domain = 162;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "4"}));
    lit::Client live(client_options(Vendor::cyclone, domain, 20000ms));
    ASSERT_TRUE(live.wait_for_server(20s));
    const std::string id = live.servers().at(0);
    const double before = median_latency_ms(live, *repo.policy, 1);  // the server's first 9 OK replies

    // a separate client process keeping 64 requests in flight, killed once it is well under way
    ServerProcess dying(load_args(Vendor::fastdds, domain, {"--concurrency", "64", "--duration-s", "120", "--timeout-ms", "60000"}),
                        LIT_LOAD_BIN);
    ASSERT_TRUE(eventually([&] { return ok_count(live, id) >= 9 + 200; }, 60s));
    ASSERT_TRUE(dying.running());
    dying.stop(SIGKILL);

    // the server finishes or drops its requests and answers the others at the usual pace (relative, generous)
    const double after = median_latency_ms(live, *repo.policy, 100);
    std::printf("dead client: median latency of another client %.2f ms before, %.2f ms after\n", before, after);
    EXPECT_LT(after, 10 * before + 500) << "median before " << before << " ms, after " << after << " ms";
    ASSERT_TRUE(eventually([&] {
        const auto st = live.status(id);
        return st && st->queue_depth() == 0 && st->counts()[msg::OK] >= 9 + 200 + 9;  // a status after ours
    }, 30s));
    EXPECT_TRUE(server.running());
}

// open-loop overload: 1,000 requests/s of 96 KiB (two 128x128 raw cameras) from 8 robots at the shipped policy one
// at a time (a few hundred a second at most). Without the queue bound the excess piles up in the server (seen red
// with --max-queue-size 100000: no BUSY, peak RSS 183 MB against 73 MB idle); with it the excess is answered BUSY
// at once and the server holds at most 8 waiting requests and the one computing (peak 79 MB, here).
// 8 robots, not one: a writer keeps its last 256 requests for repair (configs/qos/, KEEP_LAST), which at 1,000/s
// from one writer is 256 ms; beside other load the server's receive thread was starved longer than that and the
// requests the socket dropped were gone before their repair (107-956 of 5,973 in 7 of 9 loaded runs). Each of 8
// writers keeps 2 s of its own.
TEST(Faults, OverloadIsAnsweredBusyWithBoundedMemoryAndRecovers) {
    constexpr int domain = 163;
    Repo repo;
#if defined(__SANITIZE_ADDRESS__)
    // under ASan freed memory waits in a quarantine (256 MiB by default) before reuse, so the server's RSS
    // follows the 570 MB this load allocates until it is full; a 16 MiB quarantine keeps the bound meaningful
    constexpr long quarantine_kib = 16 * 1024;
    const std::string asan = std::getenv("ASAN_OPTIONS") ? std::getenv("ASAN_OPTIONS") : "";
    setenv("ASAN_OPTIONS", (asan + (asan.empty() ? "" : ":") + "quarantine_size_mb=16").c_str(), 1);
#else
    constexpr long quarantine_kib = 0;
#endif
    ServerProcess server(server_args(Vendor::fastdds, domain, repo,
                                     {"--max-queue-size", "8", "--max-batch-size", "1", "--threads", "1", "--model",
                                      "big=" LIT_SOURCE_DIR "/models/default.safetensors"}));
    auto co = client_options(Vendor::fastdds, domain, 20000ms);
    co.model = "tiny";
    lit::Client client(co);
    ASSERT_TRUE(client.wait_for_server(20s));
    median_latency_ms(client, *repo.policy, 1);  // warm
    const long idle = rss_kib(server.pid());
    ASSERT_GT(idle, 0);

    const std::string json = repo.dir.file("overload.json");
    std::atomic<long> peak{idle};
    {
        ServerProcess load(load_args(Vendor::fastdds, domain, {"--model", "big", "--raw", "--rate", "1000", "--robots", "8", "--duration-s", "6",
                                                               "--timeout-ms", "20000", "--json", json}),
                           LIT_LOAD_BIN);
        ThreadGroup sampler;
        sampler.add([&] {
            while (!sampler.stop) {
                peak = std::max(peak.load(), rss_kib(server.pid()));
                std::this_thread::sleep_for(100ms);
            }
        });
        EXPECT_EQ(load.stop(0), 0);
    }
    const auto steps = nlohmann::json::parse(std::ifstream(json));
    ASSERT_EQ(steps.size(), 1u);
    const auto& st = steps[0]["status"];
    const uint64_t requests = steps[0]["requests"], ok = st["OK"], busy = st["BUSY"];
    std::printf("overload: %llu requests, %llu OK, %llu BUSY; server RSS idle %ld KiB, peak %ld KiB\n",
                (unsigned long long)requests, (unsigned long long)ok, (unsigned long long)busy, idle, peak.load());
    EXPECT_GT(busy, 0u);
    EXPECT_GT(ok, 0u);
    EXPECT_EQ(ok + busy, requests);  // every request answered, none timed out
    // 9 requests of 96 KiB, the reader's history (at most 256 samples) and the replies: well under 64 MiB; the
    // unbounded queue grew past it within seconds
    EXPECT_LT(peak, idle + 64 * 1024 + quarantine_kib) << "idle " << idle << " KiB";
    // load gone: every request is OK again
    median_latency_ms(client, *repo.policy, 200);
}

TEST(Faults, CorruptCheckpointInTheWatchedRepositoryIsRefusedAndAValidOneIsPickedUp) {
    constexpr int domain = 164;
    Repo repo;
    const std::string other = repo.dir.file("other.safetensors");
    lit::write_random_checkpoint(other, tiny_config(), vocab, 5);
    const auto other_engine = lit::Policy::load(other, {}, lit::CheckpointStorage::copied);  // its file is truncated below
    const std::string other_version = lit::server::content_hash(other);
    ServerProcess server(server_args(Vendor::cyclone, domain, repo, {"--watch"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    auto co = client_options(Vendor::cyclone, domain, 10000ms);
    co.participant = dds;
    co.model = "tiny";  // the default would be "other", the first by name
    lit::Client client(co);
    co.model = "other";
    lit::Client other_client(co);
    ASSERT_TRUE(client.wait_for_server(20s) && other_client.wait_for_server(20s));
    auto versions = [&] {
        std::map<std::string, std::string> v;
        for (const auto& r : client.control(msg::LIST, "", "", 5000ms))
            for (const auto& m : r.models()) v[m.name()] = m.version();
        return v;
    };
    // a new file served means a scan ran after everything written before it
    auto scanned = [&](const std::string& probe) {
        lit::write_random_checkpoint(repo.dir.file(probe + ".safetensors"), tiny_config(), vocab, 8);
        return eventually([&] { return versions().count(probe) > 0; }, 30s);
    };
    auto serves = [&](lit::Client& c, const lit::Policy& engine, const std::string& version, unsigned seed) {
        const Obs o = make_obs(seed);
        const auto r = c.infer(o.obs);
        expect_same_chunk(r.reply, engine.infer(o.obs));
        EXPECT_EQ(r.reply.version(), version);
    };

    // truncated: the first half of a valid checkpoint, renamed over the served file; garbage under a new name;
    // and the other model's file truncated in place, under the server's feet (it serves a private copy)
    const std::string whole = repo.dir.file("whole.tmp"), half = repo.dir.file("half.tmp"), junk = repo.dir.file("junk.tmp");
    lit::write_random_checkpoint(whole, tiny_config(), vocab, 7);
    {
        std::ifstream in(whole, std::ios::binary);
        const std::string bytes((std::istreambuf_iterator<char>(in)), {});
        std::ofstream(half, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
        std::ofstream(junk) << "{\"not\": \"a checkpoint\"}";
    }
    fs::rename(half, repo.path);
    fs::rename(junk, repo.dir.file("junk.safetensors"));
    fs::resize_file(other, 1000);
    ASSERT_TRUE(scanned("probe1"));
    ASSERT_TRUE(scanned("probe2"));  // a second full scan, in case the first began before the renames
    auto v = versions();
    EXPECT_EQ(v["tiny"], repo.version);  // the old version keeps serving
    EXPECT_EQ(v["other"], other_version);
    EXPECT_EQ(v.count("junk"), 0u);
    for (unsigned seed = 1; seed <= 3; ++seed) {
        serves(client, *repo.policy, repo.version, seed);
        serves(other_client, *other_engine, other_version, seed);
    }
    EXPECT_TRUE(server.running());

    // a valid replacement, written atomically, is picked up; the other model is untouched
    lit::write_random_checkpoint(repo.path, tiny_config(), vocab, 9);
    const auto v2_engine = lit::Policy::load(repo.path);
    const std::string v2 = lit::server::content_hash(repo.path);
    ASSERT_TRUE(eventually([&] { return versions()["tiny"] == v2; }, 30s));
    serves(client, *v2_engine, v2, 4);
    serves(other_client, *other_engine, other_version, 4);
}

TEST(Faults, RepliesNeverCarryAnotherClientsRequest) {
    constexpr int domain = 165, n_peers = 4, per_peer = 16;
    Repo repo;
    // batches of up to 8 gathered for 5 ms: the same request id from several clients lands in one batch
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--max-batch-size", "8", "--max-queue-delay-us", "5000"}));
    auto fast = lit::wire::Participant::create(loopback(Vendor::fastdds, domain));
    auto cyc = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    auto co = client_options(Vendor::cyclone, domain);
    co.participant = cyc;
    lit::Client handshake(co);
    ASSERT_TRUE(handshake.wait_for_server(20s));
    RawPeer observer(fast, "");
    std::vector<std::unique_ptr<RawPeer>> peers;
    for (int p = 0; p < n_peers; ++p) peers.push_back(std::make_unique<RawPeer>(p % 2 ? cyc : fast, "robot-" + std::to_string(p)));
    ASSERT_TRUE(observer.matched());  // both ways: the server's reply writer sees the observer's reader
    for (auto& p : peers) ASSERT_TRUE(p->matched());

    // every peer counts its request ids 1, 2, 3, ... as each client does; each sends its own observations
    auto seed_of = [](int peer, uint64_t id) { return unsigned(peer * 1000 + int(id)); };
    for (uint64_t id = 1; id <= per_peer; ++id)
        for (int p = 0; p < n_peers; ++p) peers[size_t(p)]->send(id, make_obs(seed_of(p, id)));
    for (auto& p : peers) ASSERT_TRUE(p->wait_count(per_peer));
    ASSERT_TRUE(eventually([&] {
        std::lock_guard lock(observer.mutex);
        return std::count_if(observer.all.begin(), observer.all.end(),
                             [&](const msg::Reply& r) { return r.client_id() != handshake.id(); }) >= n_peers * per_peer;
    }));

    std::map<std::pair<std::string, uint64_t>, int> answered;
    uint32_t largest = 0;
    std::lock_guard lock(observer.mutex);
    for (const auto& r : observer.all) {
        if (r.client_id() == handshake.id()) continue;  // its connection pings
        const auto dash = r.client_id().rfind('-');
        ASSERT_EQ(r.client_id().rfind("robot-", 0), 0u) << "a reply for '" << r.client_id() << "', who sent nothing";
        const int p = std::stoi(r.client_id().substr(dash + 1));
        ASSERT_TRUE(p < n_peers && r.request_id() >= 1 && r.request_id() <= per_peer) << r.client_id() << "/" << r.request_id();
        SCOPED_TRACE(r.client_id() + "/" + std::to_string(r.request_id()));
        // the reply for (client, id) is the answer to what that client sent under that id
        expect_same_chunk(r, repo.policy->infer(make_obs(seed_of(p, r.request_id())).obs));
        ++answered[{r.client_id(), r.request_id()}];
        largest = std::max(largest, r.timings().batch_size());
    }
    EXPECT_EQ(answered.size(), size_t(n_peers * per_peer));
    for (const auto& [key, n] : answered) EXPECT_EQ(n, 1) << key.first << "/" << key.second << " answered " << n << " times";
    EXPECT_GT(largest, 1u);  // requests of several clients did share batches
}

// two robots configured with the same client_id (two participants, as two processes are, one per vendor) each
// get the answer to their own request: replies and duplicate detection follow the DDS writer that sent it.
// Before, the second robot's request id was taken for a resend of the first's and answered with its chunk.
TEST(Faults, TwoClientsSharingAnIdEachGetTheAnswerToTheirOwnRequests) {
    constexpr int domain = 222, rounds = 6;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    lit::ClientOptions oa = client_options(Vendor::fastdds, domain), ob = client_options(Vendor::cyclone, domain);
    oa.client_id = ob.client_id = "robot-7";
    lit::Client ca(oa), cb(ob);
    ASSERT_TRUE(ca.wait_for_server(20s));
    ASSERT_TRUE(cb.wait_for_server(20s));
    // both count their request ids from 1: every round, each sends an id the other has used or will use
    for (unsigned i = 0; i < rounds; ++i) {
        SCOPED_TRACE("round " + std::to_string(i));
        const Obs a = make_obs(2 * i), b = make_obs(2 * i + 1);
        auto fa = ca.infer_async(a.obs);
        const auto rb = cb.infer(b.obs);
        const auto ra = fa.get();
        expect_same_chunk(ra.reply, repo.policy->infer(a.obs));
        expect_same_chunk(rb.reply, repo.policy->infer(b.obs));
        EXPECT_GT(ra.reply.timings().batch_size(), 0u);  // computed, not answered from the other robot's reply
        EXPECT_GT(rb.reply.timings().batch_size(), 0u);
    }
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

}  // namespace
