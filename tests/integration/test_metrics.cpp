// test_metrics: lit-server's HTTP endpoints against real clients and the field's own tools: the counters agree
// exactly with what the clients saw, the text passes `promtool check metrics`, a real Prometheus scrapes it, and
// /readyz says when nothing can be served.
#include "loopback.h"

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <regex>

namespace {

using namespace lit;
using namespace lit::test;

// the sum of a metric's samples whose label set contains every `labels` pair (Prometheus text format)
double sample_sum(const std::string& text, const std::string& name, const std::map<std::string, std::string>& labels = {}) {
    double sum = 0;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
        if (line.empty() || line[0] == '#' || line.rfind(name, 0) != 0) continue;
        const size_t after = name.size();
        if (after < line.size() && line[after] != '{' && line[after] != ' ') continue;  // a longer name
        bool all = true;
        for (const auto& [k, v] : labels) all = all && line.find(k + "=\"" + v + "\"") != std::string::npos;
        if (all) sum += std::stod(line.substr(line.rfind(' ') + 1));
    }
    return sum;
}

std::string get(int port, const std::string& path, int* status = nullptr) {
    httplib::Client http("127.0.0.1", port);
    http.set_read_timeout(5, 0);
    auto r = http.Get(path.c_str());
    if (status) *status = r ? r->status : -1;
    return r ? r->body : "";
}

TEST(Metrics, CountersAgreeWithTheClientsAndPromtoolAcceptsThem) {
    constexpr int domain = 171, port = 18171;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--http-port", std::to_string(port)}));
    lit::Client client(client_options(Vendor::fastdds, domain));
    ASSERT_TRUE(client.wait_for_server(20s));
    int status = 0;
    ASSERT_TRUE(eventually([&] { return get(port, "/healthz", &status) == "ok\n"; }, 10s));
    EXPECT_EQ(get(port, "/readyz", &status), "ready\n");
    EXPECT_EQ(status, 200);

    // 12 good requests, 3 with a bad state, 2 for a model nobody serves: what the clients saw...
    std::map<msg::StatusCode, int> seen;
    for (int i = 0; i < 12; ++i) ++seen[client.infer(make_obs(unsigned(i) + 1).obs).reply.status()];
    for (int i = 0; i < 3; ++i) {
        Obs bad = make_obs(50 + unsigned(i));
        bad.obs.state.pop_back();
        ++seen[client.infer(bad.obs).reply.status()];
    }
    ClientOptions other = client_options(Vendor::fastdds, domain);
    other.model = "nobody";
    lit::Client stranger(other);
    ASSERT_TRUE(stranger.wait_for_server(20s));
    for (int i = 0; i < 2; ++i) ++seen[stranger.infer(make_obs(9).obs).reply.status()];
    ASSERT_EQ(seen[msg::OK], 12);
    ASSERT_EQ(seen[msg::INVALID_ARGUMENT], 3);
    ASSERT_EQ(seen[msg::UNKNOWN_MODEL], 2);

    // ... is what the server counted, by model, version and status (replies are counted as they are written:
    // the last one may still be on its way into the counter when the client already has it)
    std::string text;
    ASSERT_TRUE(eventually([&] {
        text = get(port, "/metrics");
        return sample_sum(text, "lit_request_duration_seconds_count") == 17;
    }, 10s)) << text;
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "tiny"}, {"version", repo.version}, {"status", "OK"}}), 12);
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "tiny"}, {"status", "INVALID_ARGUMENT"}}), 3);
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "unknown"}, {"status", "UNKNOWN_MODEL"}}), 2);
    EXPECT_EQ(sample_sum(text, "lit_requests_total"), 17);
    EXPECT_EQ(sample_sum(text, "lit_inference_duration_seconds_count", {{"model", "tiny"}}), 12);
    EXPECT_EQ(sample_sum(text, "lit_batch_size_sum", {{"model", "tiny"}}), 12);  // every computed request once
    EXPECT_EQ(sample_sum(text, "lit_model_loads_total", {{"model", "tiny"}}), 1);
    EXPECT_EQ(sample_sum(text, "lit_model_version_info", {{"model", "tiny"}, {"version", repo.version}}), 1);
    EXPECT_EQ(sample_sum(text, "lit_queue_depth"), 0);
    EXPECT_GT(sample_sum(text, "process_resident_memory_bytes"), 1e6);
    EXPECT_GE(sample_sum(text, "lit_dds_matched_requesters"), 2);  // both clients' reply readers

    // the field's checker accepts the exposition
    const std::string file = repo.dir.file("metrics.txt");
    std::ofstream(file) << text;
    const auto [rc, out] = run_tool("promtool check metrics < " + file);
    EXPECT_EQ(rc, 0) << out;

    // the model list names what is served
    const auto models = nlohmann::json::parse(get(port, "/v1/models"));
    ASSERT_EQ(models["models"].size(), 1u);
    EXPECT_EQ(models["models"][0]["name"], "tiny");
    EXPECT_EQ(models["models"][0]["version"], repo.version);
    EXPECT_EQ(models["models"][0]["horizon"], 4);

    // a swap and a refused checkpoint are counted; with the last model unloaded, /readyz says why it is not ready
    write_random_checkpoint(repo.dir.file("v2.bin"), tiny_config(), vocab, 2);
    ASSERT_EQ(client.control(msg::LOAD, "tiny", "v2.bin", 10000ms).at(0).status(), msg::OK);
    std::ofstream(repo.dir.file("broken.bin")) << "not a checkpoint";
    EXPECT_EQ(client.control(msg::LOAD, "tiny", "broken.bin", 10000ms).at(0).status(), msg::INVALID_ARGUMENT);
    text = get(port, "/metrics");
    EXPECT_EQ(sample_sum(text, "lit_model_swaps_total", {{"model", "tiny"}}), 1);
    EXPECT_EQ(sample_sum(text, "lit_model_load_failures_total", {{"model", "tiny"}}), 1);
    EXPECT_EQ(sample_sum(text, "lit_model_version_info", {{"model", "tiny"}}), 1);  // one version serves at a time
    EXPECT_EQ(sample_sum(text, "lit_model_version_info", {{"model", "tiny"}, {"version", repo.version}}), 0);
    ASSERT_EQ(client.control(msg::UNLOAD, "tiny", "", 10000ms).at(0).status(), msg::OK);
    EXPECT_EQ(get(port, "/readyz", &status), "no model loaded\n");
    EXPECT_EQ(status, 503);
    EXPECT_EQ(get(port, "/healthz", &status), "ok\n");  // alive all the same
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

TEST(Metrics, APrometheusServerScrapesIt) {
    constexpr int domain = 172, port = 18172, prom_port = 19172;
    if (std::system("command -v prometheus > /dev/null") != 0) GTEST_SKIP() << "no prometheus binary";
    Repo repo;
    ServerProcess server(server_args(Vendor::cyclone, domain, repo, {"--http-port", std::to_string(port)}));
    lit::Client client(client_options(Vendor::cyclone, domain));
    ASSERT_TRUE(client.wait_for_server(20s));
    for (int i = 0; i < 5; ++i) ASSERT_EQ(client.infer(make_obs(unsigned(i) + 1).obs).reply.status(), msg::OK);
    const std::string config = repo.dir.file("prometheus.yml");
    std::ofstream(config) << "global: {scrape_interval: 1s}\nscrape_configs:\n  - job_name: lit\n    static_configs:\n"
                             "      - targets: ['127.0.0.1:" << port << "']\n";
    ServerProcess prometheus({"--config.file=" + config, "--storage.tsdb.path=" + repo.dir.file("tsdb"),
                              "--web.listen-address=127.0.0.1:" + std::to_string(prom_port), "--log.level=warn"},
                             "/usr/bin/prometheus");
    // its HTTP API answers the query with what the clients sent
    double ok = -1;
    const bool scraped = eventually([&] {
        const std::string body = get(prom_port, "/api/v1/query?query=sum(lit_requests_total%7Bstatus%3D%22OK%22%7D)");
        const auto j = nlohmann::json::parse(body, nullptr, false);
        if (j.is_discarded() || j.value("status", "") != "success" || j["data"]["result"].empty()) return false;
        ok = std::stod(j["data"]["result"][0]["value"][1].get<std::string>());
        return true;
    }, 40s);
    ASSERT_TRUE(scraped);
    EXPECT_EQ(ok, 5);
    prometheus.stop(SIGTERM);
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

// SIGTERM: /readyz answers 503 "draining" while the queued requests are computed, then the server goes away.
// The queue is made long on purpose: batches of one request of the shipped policy (a few ms each), 120 queued
TEST(Metrics, ReadyzSaysDrainingWhileTheQueueEmpties) {
    constexpr int domain = 173, port = 18173;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo,
                                     {"--http-port", std::to_string(port), "--model", "slow=models/default.safetensors",
                                      "--max-batch-size", "1"}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::fastdds, domain));
    lit::ClientOptions co = client_options(Vendor::fastdds, domain);
    co.participant = dds;
    lit::Client handshake(co);
    ASSERT_TRUE(handshake.wait_for_server(20s));
    int status = 0;
    ASSERT_TRUE(eventually([&] { return get(port, "/readyz", &status) == "ready\n"; }, 10s));
    RawPeer peer(dds);
    ASSERT_TRUE(peer.matched());
    const Obs o = make_obs(4);
    for (uint64_t id = 1; id <= 120; ++id) peer.send(id, o);  // the default model: "slow" sorts before "tiny"
    ASSERT_TRUE(eventually([&] { return sample_sum(get(port, "/metrics"), "lit_queue_depth") >= 20; }, 10s));
    std::thread term([&] { EXPECT_EQ(server.stop(SIGTERM), 0); });
    std::set<std::string> seen;
    for (auto until = std::chrono::steady_clock::now() + 20s; std::chrono::steady_clock::now() < until;) {
        const std::string body = get(port, "/readyz", &status);
        if (status < 0) break;  // gone
        seen.insert(std::to_string(status) + " " + body);
    }
    term.join();
    EXPECT_TRUE(seen.count("503 draining: new requests are answered BUSY while the queued ones finish\n"))
        << testing::PrintToString(seen);
    // every request was answered before the server left (computed, or BUSY past the client's 32 waiting); the
    // ids of those that never came say where a loss happened
    peer.wait_count(120, 10s);
    int answered = 0;
    std::string missing;
    for (uint64_t id = 1; id <= 120; ++id) {
        const bool got = peer.wait(id, 0s).has_value();
        answered += got;
        if (!got) missing += " " + std::to_string(id);
    }
    EXPECT_EQ(missing, "");
    EXPECT_EQ(answered, 120);
}

// a checkpoint whose action statistics overflow float for some observations (action 0 = a * 1e38 + 3e38): the
// engine's own chunk is then infinite. Those requests are answered INTERNAL, counted, and the others of the same
// engine pass get their chunks. Before, the infinite chunks went out with status OK.
TEST(Metrics, NonFiniteChunksAreAnsweredInternalCountedAndSpareTheirBatch) {
    constexpr int domain = 223, port = 18223, n_each = 3;
    TempDir dir;
    const std::string path = dir.file("tiny.safetensors");
    {
        const std::string plain = dir.file("plain.bin");
        write_random_checkpoint(plain, tiny_config(), vocab, 1);
        const auto ck = Checkpoint::open(plain);
        std::vector<TensorData> t;
        for (const auto& [n, v] : ck.tensors()) t.push_back({n, v.shape, {v.data, v.numel}});
        Normalization norm = normalization_from_json(nlohmann::json::parse(ck.metadata().at("normalization")));
        norm.action_mean[0] = 3e38f, norm.action_std[0] = 1e38f;
        auto meta = ck.metadata();
        meta["normalization"] = lit::to_json(norm).dump();
        write_checkpoint(path, t, meta);
        fs::remove(plain);
    }
    const auto engine = Policy::load(path);
    auto finite = [](const ActionChunk& c) {
        return std::all_of(c.actions.begin(), c.actions.end(), [](float a) { return std::isfinite(a); });
    };
    std::vector<unsigned> good, bad;  // observations whose engine chunk is finite, and not
    for (unsigned s = 0; s < 200 && (good.size() < n_each || bad.size() < n_each); ++s) {
        const ActionChunk c = engine->infer(make_obs(s).obs);
        ASSERT_TRUE(c.ok()) << c.error;
        auto& kind = finite(c) ? good : bad;
        if (kind.size() < n_each) kind.push_back(s);
    }
    ASSERT_EQ(good.size(), size_t(n_each));
    ASSERT_EQ(bad.size(), size_t(n_each));

    // one engine pass of all six: the batch runs when it is full
    ServerProcess server({"--config", "configs/server.yaml", "--vendor", "cyclone", "--domain", std::to_string(domain),
                          "--repository", dir.str(), "--log-level", "error", "--http-port", std::to_string(port),
                          "--max-batch-size", std::to_string(2 * n_each), "--max-queue-delay-us", "60000000"});
    auto dds = wire::Participant::create(loopback(Vendor::cyclone, domain));
    RawPeer peer(dds, "overflow");
    ASSERT_TRUE(peer.matched(20000ms));
    std::vector<unsigned> order;
    for (int k = 0; k < n_each; ++k) order.push_back(good[size_t(k)]), order.push_back(bad[size_t(k)]);
    for (size_t k = 0; k < order.size(); ++k) peer.send(k + 1, make_obs(order[k]));
    for (size_t k = 0; k < order.size(); ++k) {
        const auto r = peer.wait(k + 1);
        ASSERT_TRUE(r);
        SCOPED_TRACE("observation " + std::to_string(order[k]));
        if (k % 2 == 0) {
            const ActionChunk want = engine->infer(make_obs(order[k]).obs);
            ASSERT_EQ(r->status(), msg::OK) << r->message();
            ASSERT_EQ(r->actions().size(), want.actions.size());
            for (size_t i = 0; i < want.actions.size(); ++i)  // action 0 is near 3e38: relative
                EXPECT_NEAR(r->actions()[i], want.actions[i], 1e-4 * std::max(1.0f, std::abs(want.actions[i])));
            EXPECT_EQ(r->timings().batch_size(), uint32_t(2 * n_each));
        } else {
            EXPECT_EQ(r->status(), msg::INTERNAL);
            EXPECT_NE(r->message().find("non-finite"), std::string::npos) << r->message();
            EXPECT_TRUE(r->actions().empty());
        }
    }
    std::string text;
    ASSERT_TRUE(eventually([&] {
        text = get(port, "/metrics");
        return sample_sum(text, "lit_requests_total") == 2 * n_each;
    }, 10s)) << text;
    EXPECT_EQ(sample_sum(text, "lit_non_finite_chunks_total", {{"model", "tiny"}}), n_each) << text;
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "tiny"}, {"status", "INTERNAL"}}), n_each);
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "tiny"}, {"status", "OK"}}), n_each);
}

// what a client names itself and its model by is bounded before anything is kept, quoted short, escaped:
// 100 kB unknown model names used to become label sets (/metrics grew from 11 kB to 11 MB) echoed whole in the
// reply; unknown names now share one label; invalid UTF-8 came back raw in the reply's message.
TEST(Metrics, ClientStringsAreBoundedQuotedShortAndKeptOutOfLabels) {
    constexpr int domain = 224, port = 18224;
    Repo repo;
    ServerProcess server(server_args(Vendor::cyclone, domain, repo, {"--http-port", std::to_string(port)}));
    auto dds = wire::Participant::create(loopback(Vendor::cyclone, domain));
    RawPeer peer(dds, "strings"), observer(dds, "");
    ASSERT_TRUE(peer.matched(20000ms) && observer.matched());
    ASSERT_TRUE(eventually([&] { return !get(port, "/metrics").empty(); }, 10s));
    const size_t metrics_before = get(port, "/metrics").size();
    const Obs o = make_obs(1);
    uint64_t id = 0;
    auto expect_reply = [&](msg::StatusCode code, const std::string& words) {
        const auto r = peer.wait(id);
        ASSERT_TRUE(r);
        EXPECT_EQ(r->status(), code) << r->message();
        EXPECT_NE(r->message().find(words), std::string::npos) << r->message().substr(0, 400);
        EXPECT_LT(r->message().size(), 400u);  // a short prefix of what was sent, not all of it
        EXPECT_NO_THROW((void)nlohmann::json(r->message()).dump()) << "not UTF-8";
    };
    for (int k = 0; k < 5; ++k) {
        peer.send(++id, o, 0, std::string(100000, char('a' + k)));
        expect_reply(msg::INVALID_ARGUMENT, "model name of 100000 bytes, over the limit of");
    }
    peer.send(++id, o, 0, "nobody");
    expect_reply(msg::UNKNOWN_MODEL, "unknown model 'nobody'");
    peer.send(++id, o, 0, "nobody\xff-else");
    expect_reply(msg::UNKNOWN_MODEL, "unknown model 'nobody\xef\xbf\xbd-else'");  // U+FFFD for the bad byte
    {
        Obs long_camera = make_obs(2);
        long_camera.obs.images[1].camera = std::string(50000, 'c');
        peer.send(++id, long_camera);
        expect_reply(msg::INVALID_ARGUMENT, "camera name of 50000 bytes, over the limit of");
        long_camera.obs.images[1].camera = std::string(100, 'c') + "\x01";
        peer.send(++id, long_camera);
        expect_reply(msg::INVALID_ARGUMENT, "unknown camera '" + std::string(64, 'c') + "'... (101 bytes)");
    }
    {   // served, with a warning that quotes the unknown word, escaped
        Obs odd_word = make_obs(3);
        odd_word.obs.instruction = "pick up the \xfe\xff cube";
        peer.send(++id, odd_word);
        expect_reply(msg::OK, "read as <unk>: '\xef\xbf\xbd\xef\xbf\xbd'");
    }
    {   // a 1 MB client id is refused before anything is kept, and not echoed: the reply names its requester
        msg::Request r;
        r.client_id(std::string(1 << 20, 'x'));
        r.request_id(424242);
        r.state(o.obs.state);
        r.instruction("pick up the cube");
        peer.writer->write(r);
        const auto answer = [&]() -> std::optional<msg::Reply> {
            std::lock_guard lock(observer.mutex);
            for (const auto& x : observer.all)
                if (x.request_id() == 424242 && x.requester() == peer.writer->guid()) return x;
            return std::nullopt;
        };
        ASSERT_TRUE(eventually([&] { return answer().has_value(); }, 10000ms));
        const msg::Reply x = *answer();
        EXPECT_EQ(x.status(), msg::INVALID_ARGUMENT);
        EXPECT_EQ(x.client_id(), "");
        EXPECT_NE(x.message().find("client_id of 1048576 bytes, over the limit of"), std::string::npos) << x.message().substr(0, 400);
        EXPECT_LT(x.message().size(), 400u);
    }
    std::string text;
    ASSERT_TRUE(eventually([&] {
        text = get(port, "/metrics");
        return sample_sum(text, "lit_requests_total") == double(id) + 1;
    }, 10s)) << text.substr(0, 2000);
    EXPECT_LT(text.size(), 30000u) << "grew from " << metrics_before;  // 11 MB before, with 100 kB labels
    EXPECT_EQ(text.find("nobody"), std::string::npos);
    EXPECT_EQ(text.find("aaaa"), std::string::npos);
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "unknown"}, {"status", "UNKNOWN_MODEL"}}), 2);
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "unknown"}, {"status", "INVALID_ARGUMENT"}}), 7);  // 5 model names, a camera, a client_id: too long
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

// 8 robots at once against batches of up to 8 gathered for 20 ms (the shipped policy, so a batch computes long
// enough to be seen in flight): the batch-size histogram holds exactly the batches the replies report (a reply
// says the size of the pass it ran in, so k replies of size k are one batch), the queue time is the replies' own,
// within each robot's round trip, and a scrape during the load saw requests in flight, never more than a batch.
TEST(Metrics, ConcurrentRequestsInBatchesAreCountedAsTheRobotsSawThem) {
    constexpr int domain = 174, port = 18174, n_robots = 8, per_robot = 10, max_batch = 8;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo,
                                     {"--http-port", std::to_string(port), "--threads", "1", "--max-batch-size",
                                      std::to_string(max_batch), "--max-queue-delay-us", "20000", "--model",
                                      "big=" LIT_SOURCE_DIR "/models/default.safetensors", "--set", "models.default=big"}));
    auto dds = wire::Participant::create(loopback(Vendor::fastdds, domain));
    std::vector<std::unique_ptr<lit::Client>> robots;
    for (int r = 0; r < n_robots; ++r) {
        auto co = client_options(Vendor::fastdds, domain, 30000ms);
        co.participant = dds;
        robots.push_back(std::make_unique<lit::Client>(co));
        ASSERT_TRUE(robots.back()->wait_for_server(20s));
    }
    ASSERT_TRUE(eventually([&] { return get(port, "/readyz") == "ready\n"; }, 10s));

    std::vector<std::vector<InferResult>> results(n_robots);  // each robot's thread fills its own
    std::atomic<int> finished{0};
    double most_in_flight = 0, most_waiting = 0;
    {
        ThreadGroup group;
        for (int r = 0; r < n_robots; ++r)
            group.add([&, r] {
                for (int i = 0; i < per_robot; ++i)
                    results[size_t(r)].push_back(robots[size_t(r)]->infer(make_obs(unsigned(r * per_robot + i)).obs));
                ++finished;
            });
        while (finished < n_robots) {  // scraped while the robots run
            const std::string text = get(port, "/metrics");
            most_in_flight = std::max(most_in_flight, sample_sum(text, "lit_in_flight"));
            most_waiting = std::max(most_waiting, sample_sum(text, "lit_queue_depth"));
            std::this_thread::sleep_for(2ms);
        }
    }

    std::map<uint32_t, int> replies_of_size;
    double queue_s = 0;
    for (const auto& robot : results)
        for (const auto& r : robot) {
            ASSERT_TRUE(r.ok()) << r.reply.message();
            const auto& t = r.reply.timings();
            ++replies_of_size[t.batch_size()];
            queue_s += t.queue_ms() / 1e3;
            EXPECT_LE(t.queue_ms(), r.latency_ms) << "the server's wait is part of the robot's round trip";
        }
    ASSERT_GT(replies_of_size.rbegin()->first, 1u) << "no batch held more than one request";
    std::map<uint32_t, int> batches_of_size;
    int batches = 0;
    for (const auto& [size, n] : replies_of_size) {
        ASSERT_EQ(n % int(size), 0) << n << " replies from batches of " << size;
        batches_of_size[size] = n / int(size);
        batches += n / int(size);
    }
    std::printf("%d requests in %d batches (size: batches)", n_robots * per_robot, batches);
    for (const auto& [size, n] : batches_of_size) std::printf(" %u: %d", size, n);
    std::printf("; scrapes saw at most %g in flight and %g waiting\n", most_in_flight, most_waiting);
    std::string text;
    ASSERT_TRUE(eventually([&] {
        text = get(port, "/metrics");
        return sample_sum(text, "lit_request_duration_seconds_count") == n_robots * per_robot;
    }, 10s)) << text;
    const std::map<std::string, std::string> big = {{"model", "big"}};
    EXPECT_EQ(sample_sum(text, "lit_requests_total", {{"model", "big"}, {"status", "OK"}}), n_robots * per_robot);
    EXPECT_EQ(sample_sum(text, "lit_batch_size_count", big), batches);
    EXPECT_EQ(sample_sum(text, "lit_batch_size_sum", big), n_robots * per_robot);
    for (const uint32_t le : {1u, 2u, 4u, 8u}) {
        int at_most = 0;
        for (const auto& [size, n] : batches_of_size) at_most += size <= le ? n : 0;
        EXPECT_EQ(sample_sum(text, "lit_batch_size_bucket", {{"model", "big"}, {"le", std::to_string(le)}}), at_most)
            << "batches of at most " << le;
    }
    EXPECT_EQ(sample_sum(text, "lit_inference_duration_seconds_count", big), n_robots * per_robot);
    EXPECT_EQ(sample_sum(text, "lit_queue_duration_seconds_count", big), n_robots * per_robot);
    EXPECT_NEAR(sample_sum(text, "lit_queue_duration_seconds_sum", big), queue_s, 1e-3 + 1e-4 * queue_s);
    EXPECT_GT(most_in_flight, 1) << "a scrape during the load saw no batch being computed";
    EXPECT_LE(most_in_flight, max_batch);
    EXPECT_LE(most_waiting, n_robots);
    EXPECT_EQ(sample_sum(text, "lit_in_flight"), 0);  // the load is over
}

}  // namespace
