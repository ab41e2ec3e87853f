// test_delivery: a robot's request is answered or reported to it as failed, never dropped unseen: two replicas with
// one SIGKILLed under load (the survivor answers everything from 3 s after the kill; robots that retry lose nothing),
// and one fast writer against a server starved of CPU. Domains 181-183.
#include "loopback.h"

#include <deque>
#include <future>
#include <numeric>

namespace {

using namespace lit::test;
namespace msg = lit::msg;
using Clock = std::chrono::steady_clock;

// OpenMP spinning collapses the engine when the test, its servers and other builds share two cores
[[maybe_unused]] const bool omp_one = setenv("OMP_NUM_THREADS", "1", 1) == 0;

struct Sent {
    Clock::time_point at;
    unsigned seed;
    lit::InferResult result;
};

// one robot's open loop: a request every `period` from `first` until `until`, whatever the replies do (a request
// waiting for a dead replica does not hold up the next); returns every request with its result.
std::vector<Sent> open_loop(lit::Client& robot, unsigned first_seed, Clock::time_point first,
                            std::chrono::microseconds period, Clock::time_point until, int image_side = 16) {
    std::deque<std::pair<Sent, std::future<lit::InferResult>>> in_flight;
    unsigned seed = first_seed;
    for (auto next = first; next < until; next += period, ++seed) {
        std::this_thread::sleep_until(next);
        in_flight.emplace_back(Sent{Clock::now(), seed, {}}, robot.infer_async(make_obs(seed, image_side).obs));
    }
    std::vector<Sent> done;
    for (auto& [s, f] : in_flight) {
        s.result = f.get();
        done.push_back(std::move(s));
    }
    return done;
}

// Two Fast DDS replicas a and b, 16 robots of `vendor` on one participant, 250 requests/s in all; a is SIGKILLed
// 3 s in and the load goes on for 6 s. Odd robots retry (the client's default 4 attempts of 2 s), even ones do not.
void replica_killed_under_load(Vendor vendor, int domain) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    // a sanitizer build checks the same failover path at half the load (125 requests/s): its slower clients and
    // servers are not what the Release suite's load bound is about
    constexpr int n_robots = 8;
#else
    constexpr int n_robots = 16;
#endif
    constexpr auto period = std::chrono::microseconds(64000);  // per robot: 16 / 64 ms = 250 requests/s
    constexpr auto settle = 3s;  // a dead replica is given up within this (the client's staleness bound)
    Repo repo;
    const auto replica = [&](const char* id) {
        return server_args(Vendor::fastdds, domain, repo, {"--server-id", id, "--threads", "1"});
    };
    ServerProcess a(replica("a")), b(replica("b"));
    auto dds = lit::wire::Participant::create(loopback(vendor, domain));
    std::vector<std::unique_ptr<lit::Client>> robots;
    for (int r = 0; r < n_robots; ++r) {
        auto co = client_options(vendor, domain, 2000ms);  // the client's default per attempt
        co.participant = dds;
        co.max_attempts = r % 2 ? 4 : 1;
        robots.push_back(std::make_unique<lit::Client>(co));
    }
    for (auto& r : robots) ASSERT_TRUE(r->wait_for_server(30s, 2));

    std::vector<std::vector<Sent>> sent(n_robots);  // each robot's thread fills its own
    std::vector<std::thread> threads;
    const auto start = Clock::now() + 100ms, kill_at = start + 3s, end = kill_at + 2 * settle;
    for (int r = 0; r < n_robots; ++r)  // staggered, so the fleet's requests are spread over each period
        threads.emplace_back([&, r] {
            sent[size_t(r)] = open_loop(*robots[size_t(r)], unsigned(r) * 100000, start + period * r / n_robots, period, end);
        });
    std::this_thread::sleep_until(kill_at);
    const auto killed = Clock::now();
    a.stop(SIGKILL);
    for (auto& t : threads) t.join();

    // per half second from the kill: requests sent, answered by a, by b, failed (what the docs record)
    std::map<int, std::array<int, 4>> windows;
    int before_a = 0, before_b = 0, after_settle = 0, failed_after_settle = 0, lost_with_retries = 0, checked = 0;
    std::string first_problems;
    const auto problem = [&](const std::string& what) {
        if (std::count(first_problems.begin(), first_problems.end(), '\n') < 8) first_problems += what + "\n";
    };
    for (int r = 0; r < n_robots; ++r)
        for (const Sent& s : sent[size_t(r)]) {
            const msg::Reply& reply = s.result.reply;
            const bool ok = s.result.ok(), retries = r % 2 == 1;
            const double since_kill_s = std::chrono::duration<double>(s.at - killed).count();
            auto& w = windows[int(std::floor(since_kill_s * 2))];
            ++w[0];
            ++w[!ok ? 3 : reply.server_id() == "a" ? 1 : 2];
            if (s.at < killed && ok) (reply.server_id() == "a" ? before_a : before_b)++;
            const std::string what = "robot " + std::to_string(r) + " seed " + std::to_string(s.seed) + " sent " +
                                     std::to_string(since_kill_s) + " s after the kill: " + lit::wire::to_string(reply.status()) +
                                     " from '" + reply.server_id() + "' after " + std::to_string(s.result.attempts) +
                                     " attempts: " + reply.message();
            if (s.at >= killed + settle) {
                ++after_settle;
                if (!ok || reply.server_id() != "b") ++failed_after_settle, problem(what);
            }
            if (retries && !ok) ++lost_with_retries, problem(what);
            if (ok && s.seed % 8 == 0) {  // the answer to this robot's own request (a sample: the engine costs CPU)
                SCOPED_TRACE(what);
                expect_same_chunk(reply, repo.policy->infer(make_obs(s.seed).obs));
                ++checked;
            }
        }
    std::printf("%s robots, replica a SIGKILLed: half-second windows from the kill (sent, by a, by b, failed)\n",
                vendor_name(vendor).c_str());
    for (const auto& [w, n] : windows) std::printf("  %+5.1f s: %4d %4d %4d %4d\n", w / 2.0, n[0], n[1], n[2], n[3]);
    ASSERT_GT(before_a, 0);  // both replicas served before the kill
    ASSERT_GT(before_b, 0);
    EXPECT_GT(checked, 0);
    // the load went on after the settle time (a request at least every 64 ms per robot, most of them)
    EXPECT_GT(after_settle, int(0.8 * n_robots * (settle / period)));
    EXPECT_EQ(failed_after_settle, 0) << "from " << settle.count() << " s after the kill, not answered OK by b:\n" << first_problems;
    EXPECT_EQ(lost_with_retries, 0) << "robots with retries on lost requests:\n" << first_problems;
    EXPECT_TRUE(b.running());
}

TEST(Failover, AReplicaKilledUnderLoadFastDdsRobotsAreAnsweredByTheSurvivor) { replica_killed_under_load(Vendor::fastdds, 181); }

TEST(Failover, AReplicaKilledUnderLoadCycloneRobotsAreAnsweredByTheSurvivor) { replica_killed_under_load(Vendor::cyclone, 182); }

// One robot writing 1,000 requests/s at a server that has the CPU 400 ms of every second (SIGSTOP for 600 ms, then
// SIGCONT, as other load on its host can do): every request ends answered by the server (OK, BUSY or
// DEADLINE_EXCEEDED) or refused by the client before it was sent (BUSY "not sent", max_in_flight); none is lost on
// the way, which the client's 30 s timeout would show. The server's own counts agree with what the robot got.
TEST(StarvedServer, OneFastWriterEveryRequestIsAnsweredOrRefusedBeforeSending) {
    constexpr int domain = 183;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--threads", "1"}));
    lit::Client robot(client_options(Vendor::fastdds, domain, 30000ms));
    ASSERT_TRUE(robot.wait_for_server(30s));
    const std::string server_id = robot.servers().at(0);
    const auto start = Clock::now(), end = start + 6s;
    std::thread starve([&] {
        while (Clock::now() < end) {
            kill(server.pid(), SIGSTOP);
            std::this_thread::sleep_for(600ms);
            kill(server.pid(), SIGCONT);
            std::this_thread::sleep_for(400ms);
        }
    });
    // 64x64 raw cameras (24 KiB a request): a stop's worth overflows the server's 4 MiB socket buffer, so what
    // was dropped there must still be in the writer's history when the server asks for it again
    const auto sent = open_loop(robot, 1, start, std::chrono::microseconds(1000), end, 64);
    starve.join();

    std::map<std::string, int> outcomes;
    std::string lost;
    for (const Sent& s : sent) {
        const msg::Reply& r = s.result.reply;
        const bool local = r.server_id().empty();
        const std::string outcome = std::string(local ? "client " : "server ") + lit::wire::to_string(r.status());
        ++outcomes[outcome];
        if (local && r.status() == msg::BUSY) {
            EXPECT_EQ(r.message().rfind("not sent: ", 0), 0u) << r.message();
        }
        if (local && r.status() != msg::BUSY && std::count(lost.begin(), lost.end(), '\n') < 8)
            lost += "seed " + std::to_string(s.seed) + ": " + r.message() + "\n";
    }
    std::printf("starved server, %zu requests at 1,000/s:", sent.size());
    for (const auto& [k, n] : outcomes) std::printf(" %s %d,", k.c_str(), n);
    std::printf("\n");
    const int answered = outcomes["server OK"] + outcomes["server BUSY"] + outcomes["server DEADLINE_EXCEEDED"];
    EXPECT_EQ(answered + outcomes["client BUSY"], int(sent.size())) << "lost on the way:\n" << lost;
    EXPECT_GT(outcomes["server OK"], 0);
    EXPECT_GT(outcomes["client BUSY"], 0);  // the bound acted: the server was starved
    // the server answered exactly what the robot got from it (its counts come with its status, every second)
    const auto server_replies = [&] {
        const auto st = robot.status(server_id);
        return st ? int(std::accumulate(st->counts().begin(), st->counts().end(), uint64_t(0))) : -1;
    };
    EXPECT_TRUE(eventually([&] { return server_replies() == answered; }, 10s))
        << "server replies " << server_replies() << ", robot got " << answered;
}

// over Fast DDS's shared-memory transport a survivor got nothing for ~9 s after the kill in 2 of 3 runs of one
// lit-load robot at 250/s (docs/reliability.md; the fleets above did not stall even over it), over UDP in none.
// No shipped profile may bring it back.
TEST(Failover, NoShippedFastDdsProfileUsesSharedMemory) {
    int profiles = 0;
    for (const auto& entry : fs::directory_iterator(LIT_SOURCE_DIR "/configs/qos")) {
        const std::string name = entry.path().filename().string();
        if (name.rfind("fastdds", 0) != 0 || entry.path().extension() != ".xml") continue;
        ++profiles;
        std::ifstream in(entry.path());
        const std::string xml((std::istreambuf_iterator<char>(in)), {});
        // Fast DDS's builtin transports include shared memory
        EXPECT_NE(xml.find("<useBuiltinTransports>false</useBuiltinTransports>"), std::string::npos) << name;
        EXPECT_EQ(xml.find("<type>SHM</type>"), std::string::npos) << name;
    }
    EXPECT_GE(profiles, 3);
}

}  // namespace
