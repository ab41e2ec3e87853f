// test_torchscript: lit-server's TorchScript backend (server/backend.h) in a real server on loopback. The modules
// are made at test time by tests/torchscript/modules.py (python3-torch), and every served chunk is compared with
// PyTorch's own output: the same eager (unscripted) module, run one observation at a time in Python on the same
// pixels, instruction (tokenised by the Python side of the documented vocabulary) and noise (lit::gaussian_noise).
#include "lit/noise.h"
#include "lit/openpi_client.h"
#include "loopback.h"

#include <nlohmann/json.hpp>

#include <set>

namespace {

using namespace lit::test;
namespace msg = lit::msg;
using nlohmann::json;

constexpr int horizon = 4, action_dim = 7;  // tests/torchscript/modules.py META

std::string python() { return fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3"; }

// the modules of tests/torchscript/modules.py, made once per test program
const std::string& modules() {
    static const std::string dir = [] {
        const std::string d = (fs::temp_directory_path() / ("lit_ts_modules_" + std::to_string(getpid()))).string();
        const std::string cmd = python() + " tests/torchscript/modules.py make " + d;
        if (std::system(cmd.c_str()) != 0) throw std::runtime_error("failed: " + cmd);
        return d;
    }();
    return dir;
}
std::string module(const std::string& name) { return modules() + "/" + name + ".pt"; }

struct Sent {
    unsigned seed;
    msg::Reply reply;
};

// make_obs(seed), its instruction followed by more words
Obs obs_of(unsigned seed, const std::string& more_words = "") {
    Obs o = make_obs(seed);
    o.obs.instruction += more_words;
    return o;
}

// PyTorch's chunks for these observations (obs_of(seed, more_words)), from the eager module behind NAME.pt
std::vector<std::vector<float>> pytorch_chunks(const std::string& name, const std::vector<unsigned>& seeds,
                                               const std::string& more_words = "") {
    json inputs = json::array();
    for (unsigned s : seeds) {
        const Obs o = obs_of(s, more_words);
        json images;
        for (const auto& img : o.obs.images) images[img.camera] = std::vector<int>(img.bytes.begin(), img.bytes.end());
        std::vector<float> noise(size_t(horizon) * action_dim);
        lit::gaussian_noise(o.obs.seed, noise.data(), noise.size());
        inputs.push_back({{"images", images}, {"state", o.obs.state}, {"instruction", o.obs.instruction}, {"noise", noise}});
    }
    TempDir dir;
    std::ofstream(dir.file("in.json")) << inputs.dump();
    const std::string cmd = python() + " tests/torchscript/modules.py reference " + modules() + " " + name + " " +
                            dir.file("in.json") + " " + dir.file("out.json");
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("failed: " + cmd);
    return json::parse(std::ifstream(dir.file("out.json"))).get<std::vector<std::vector<float>>>();
}

void expect_chunk(const msg::Reply& r, const std::vector<float>& want, float tolerance = 1e-4f) {
    ASSERT_EQ(r.status(), msg::OK) << r.message();
    ASSERT_EQ(r.horizon(), uint32_t(horizon));
    ASSERT_EQ(r.action_dim(), uint32_t(action_dim));
    ASSERT_EQ(r.actions().size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) ASSERT_NEAR(r.actions()[i], want[i], tolerance) << "action " << i;
    EXPECT_TRUE(r.goal_pose().empty());  // a TorchScript policy returns actions only
}

lit::ClientOptions for_model(Vendor v, int domain, const std::string& model,
                             std::shared_ptr<lit::wire::Participant> participant = nullptr) {
    auto o = client_options(v, domain, 30000ms);
    o.model = model;
    o.participant = std::move(participant);
    return o;
}

std::vector<std::string> with_models(std::vector<std::string> args, const std::vector<std::string>& models) {
    for (const auto& m : models) args.insert(args.end(), {"--model", m});
    return args;
}

std::vector<std::string> args(Vendor v, int domain, const std::string& repository, std::vector<std::string> extra = {}) {
    std::vector<std::string> a = {"--config", "configs/server.yaml", "--vendor", vendor_name(v), "--domain",
                                  std::to_string(domain), "--repository", repository, "--log-level", "warn"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
}

// copied in beside its final name, then renamed over it (atomic)
void put(const std::string& from, const std::string& to) {
    fs::copy_file(from, to + ".part", fs::copy_options::overwrite_existing);
    fs::rename(to + ".part", to);
}

TEST(TorchScript, ServedChunksEqualPyTorchsOwnOutputForTheSameInputsAndNoise) {
    constexpr int domain = 180;
    TempDir repo;
    ServerProcess server(with_models(args(Vendor::fastdds, domain, repo.str()), {"flow=" + module("a"), "act=" + module("act")}));
    lit::Client flow(for_model(Vendor::fastdds, domain, "flow")), act(for_model(Vendor::fastdds, domain, "act"));
    ASSERT_TRUE(flow.wait_for_server(30s));
    ASSERT_TRUE(act.wait_for_server(30s));
    const auto meta = flow.model_info("flow");
    ASSERT_TRUE(meta);
    EXPECT_EQ(meta->cameras(), (std::vector<std::string>{"agentview", "wrist"}));
    EXPECT_EQ(meta->image_size(), 16u);
    EXPECT_EQ(meta->state_dim(), 8u);
    EXPECT_EQ(meta->horizon(), uint32_t(horizon));
    EXPECT_EQ(meta->version(), lit::server::content_hash(module("a")));
    const std::vector<unsigned> seeds = {1, 2, 3, 4, 5};
    for (const std::string name : {"a", "act"}) {
        lit::Client& client = name == "a" ? flow : act;
        // plain instructions, and one with words the vocabulary lacks (<unk> on both sides)
        for (const std::string more : {"", " and grab it"}) {
            const auto want = pytorch_chunks(name, seeds, more);
            for (size_t k = 0; k < seeds.size(); ++k) {
                SCOPED_TRACE(name + " seed " + std::to_string(seeds[k]) + more);
                const auto r = client.infer(obs_of(seeds[k], more).obs);
                expect_chunk(r.reply, want[k]);
                if (!more.empty()) EXPECT_NE(r.reply.message().find("'grab'"), std::string::npos) << r.reply.message();
            }
        }
    }
    // the noise is the request's: the same seed gives the same chunk, another seed another (for the flow policy)
    Obs o = make_obs(1);
    const auto first = flow.infer(o.obs).reply.actions();
    EXPECT_EQ(flow.infer(o.obs).reply.actions(), first);
    o.obs.seed += 1;
    EXPECT_NE(flow.infer(o.obs).reply.actions(), first);
    // a shape that does not fit is answered with an error naming it, and the server goes on
    o.obs.state.resize(5);
    auto bad = flow.infer(o.obs).reply;
    EXPECT_EQ(bad.status(), msg::INVALID_ARGUMENT);
    EXPECT_NE(bad.message().find("state has 5 values, expected 8"), std::string::npos) << bad.message();
    expect_chunk(flow.infer(make_obs(3).obs).reply, pytorch_chunks("a", {3})[0]);
}

TEST(TorchScript, ABatchOfSeveralRobotsEqualsEachAloneAndAModuleErrorIsAnsweredNotACrash) {
    constexpr int domain = 181, robots = 6;
    TempDir repo;
    // a batch can only go full: the delay is far longer than the test
    ServerProcess server(with_models(args(Vendor::cyclone, domain, repo.str(), {"--max-batch-size", std::to_string(robots),
                                                                               "--max-queue-delay-us", "60000000"}),
                                     {"flow=" + module("a"), "raises=" + module("raises")}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::cyclone, domain));
    std::vector<std::unique_ptr<lit::Client>> clients;
    std::vector<std::unique_ptr<lit::Client>> raising;
    for (int c = 0; c < robots; ++c) {
        clients.push_back(std::make_unique<lit::Client>(for_model(Vendor::cyclone, domain, "flow", dds)));
        raising.push_back(std::make_unique<lit::Client>(for_model(Vendor::cyclone, domain, "raises", dds)));
        ASSERT_TRUE(clients.back()->wait_for_server(30s));
        ASSERT_TRUE(raising.back()->wait_for_server(30s));
    }
    std::vector<unsigned> seeds;
    std::vector<Obs> obs;
    for (int c = 0; c < robots; ++c) seeds.push_back(unsigned(60 + c)), obs.push_back(make_obs(seeds.back()));
    std::vector<std::future<lit::InferResult>> futures;
    for (int c = 0; c < robots; ++c) futures.push_back(clients[size_t(c)]->infer_async(obs[size_t(c)].obs));
    const auto alone = pytorch_chunks("a", seeds);
    for (int c = 0; c < robots; ++c) {
        const auto r = futures[size_t(c)].get();
        EXPECT_EQ(r.reply.timings().batch_size(), uint32_t(robots));
        expect_chunk(r.reply, alone[size_t(c)]);
    }
    // the module raising fails its batch with INTERNAL naming what it raised; the batch after it is served
    futures.clear();
    for (int c = 0; c < robots; ++c) {
        Obs& o = obs[size_t(c)];
        if (c == 0) o.obs.state[0] = 500.0f;
        futures.push_back(raising[size_t(c)]->infer_async(o.obs));
    }
    for (int c = 0; c < robots; ++c) {
        const auto r = futures[size_t(c)].get().reply;
        EXPECT_EQ(r.status(), msg::INTERNAL);
        EXPECT_NE(r.message().find("state[0] above 100"), std::string::npos) << r.message();
    }
    obs[0].obs.state[0] = 1.0f;
    futures.clear();
    for (int c = 0; c < robots; ++c) futures.push_back(raising[size_t(c)]->infer_async(obs[size_t(c)].obs));
    for (int c = 0; c < robots; ++c) {
        const auto r = futures[size_t(c)].get().reply;
        ASSERT_EQ(r.status(), msg::OK) << r.message();
        // noise + state[0]: the module saw this robot's own row of the batch
        std::vector<float> noise(size_t(horizon) * action_dim);
        lit::gaussian_noise(obs[size_t(c)].obs.seed, noise.data(), noise.size());
        for (size_t i = 0; i < noise.size(); ++i) ASSERT_NEAR(r.actions()[i], noise[i] + obs[size_t(c)].obs.state[0], 1e-5f);
    }
}

TEST(TorchScript, HotSwapBetweenTwoVersionsUnderLoadFailsNone) {
    constexpr int domain = 182, n_threads = 4;
    TempDir repo;
    const std::string file = repo.file("ts.pt");
    put(module("a"), file);
    const std::string va = lit::server::content_hash(module("a")), vb = lit::server::content_hash(module("b"));
    ServerProcess server(args(Vendor::fastdds, domain, repo.str(), {"--max-batch-size", "4", "--max-queue-delay-us", "500"}));
    lit::Client admin(client_options(Vendor::fastdds, domain));
    ASSERT_TRUE(admin.wait_for_server(30s));
    std::vector<std::vector<std::pair<unsigned, lit::InferResult>>> seen(n_threads);
    std::atomic<int> total{0}, started{0}, lost{0};
    ThreadGroup group;
    for (int t = 0; t < n_threads; ++t)
        group.add([&, t] {
            auto co = for_model(t % 2 ? Vendor::cyclone : Vendor::fastdds, domain, "ts");
            co.timeout = 5000ms;
            co.max_attempts = 4;  // a request dropped in the swap would be retried: attempts == 1 below says none was
            lit::Client c(co);
            if (!c.wait_for_server(30s)) return void(++lost);
            ++started;
            for (int i = 0; !group.stop; ++i) {
                const unsigned seed = unsigned(t * 100000 + i);
                seen[size_t(t)].emplace_back(seed, c.infer(make_obs(seed).obs));
                ++total;
            }
        });
    const auto wait_total = [&](int n) { return eventually([&] { return total >= n; }, 60s); };
    ASSERT_TRUE(eventually([&] { return started + lost == n_threads; }, 60s));
    ASSERT_EQ(lost, 0);
    ASSERT_TRUE(wait_total(total + 40));
    put(module("b"), file);
    const auto replies = admin.control(msg::LOAD, "ts", "", 20000ms);
    ASSERT_EQ(replies.size(), 1u);
    ASSERT_EQ(replies[0].status(), msg::OK) << replies[0].message();
    EXPECT_NE(replies[0].message().find(va + " -> " + vb), std::string::npos) << replies[0].message();
    ASSERT_TRUE(wait_total(total + 40));
    group.join();

    std::map<std::string, std::vector<unsigned>> seeds;  // by version
    std::map<std::string, std::vector<const msg::Reply*>> by_version;
    for (const auto& per_thread : seen) {
        ASSERT_FALSE(per_thread.empty());
        std::vector<std::string> order;
        for (const auto& [seed, r] : per_thread) {
            ASSERT_EQ(r.reply.status(), msg::OK) << r.reply.message();
            EXPECT_EQ(r.attempts, 1);
            ASSERT_TRUE(r.reply.version() == va || r.reply.version() == vb) << r.reply.version();
            seeds[r.reply.version()].push_back(seed);
            by_version[r.reply.version()].push_back(&r.reply);
            if (order.empty() || order.back() != r.reply.version()) order.push_back(r.reply.version());
        }
        EXPECT_LE(order.size(), 2u) << "a client went back to the old version";
    }
    ASSERT_EQ(seeds.size(), 2u);  // both versions answered
    for (const auto& [version, list] : seeds) {
        const auto want = pytorch_chunks(version == va ? "a" : "b", list);
        for (size_t k = 0; k < list.size(); ++k) expect_chunk(*by_version[version][k], want[k]);
    }
}

TEST(TorchScript, BrokenArchivesAreRefusedByNameAndTheOldVersionKeepsServing) {
    constexpr int domain = 183;
    TempDir repo;
    put(module("a"), repo.file("ts.pt"));
    fs::create_directories(repo.file("bad"));
    {
        // half an archive, and a file that only starts like one
        std::ifstream in(module("a"), std::ios::binary);
        std::string bytes((std::istreambuf_iterator<char>(in)), {});
        std::ofstream(repo.file("bad/truncated.pt"), std::ios::binary) << bytes.substr(0, bytes.size() / 2);
        std::ofstream(repo.file("bad/junk.pt"), std::ios::binary) << "PK\x03\x04 not really a zip archive";
    }
    for (const std::string name : {"wrong_signature", "wrong_output", "no_meta"})
        fs::copy_file(module(name), repo.file("bad/" + name + ".pt"));
    ServerProcess server(args(Vendor::cyclone, domain, repo.str()));
    lit::Client client(for_model(Vendor::cyclone, domain, "ts"));
    ASSERT_TRUE(client.wait_for_server(30s));
    const auto want = pytorch_chunks("a", {7})[0];
    const std::string va = lit::server::content_hash(module("a"));
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"truncated", "not a loadable TorchScript archive"},
        {"junk", "not a loadable TorchScript archive"},
        {"wrong_signature", "does not take what lit_meta.json's instruction 'tokens' passes"},
        {"wrong_output", "output: the module returned a Float tensor of shape [2, 3, 7], expected"},
        {"no_meta", "the archive has no lit_meta.json"}};
    for (const auto& [file, says] : cases) {
        SCOPED_TRACE(file);
        const auto replies = client.control(msg::LOAD, "ts", "bad/" + file + ".pt", 20000ms);
        ASSERT_EQ(replies.size(), 1u);
        EXPECT_EQ(replies[0].status(), msg::INVALID_ARGUMENT);
        EXPECT_NE(replies[0].message().find("refused, the old version keeps serving"), std::string::npos) << replies[0].message();
        EXPECT_NE(replies[0].message().find(says), std::string::npos) << replies[0].message();
        const auto r = client.infer(make_obs(7).obs).reply;
        EXPECT_EQ(r.version(), va);
        expect_chunk(r, want);
    }
}

TEST(TorchScript, BothBackendsServeInOneServerOverDdsAndOpenpi) {
    constexpr int domain = 184;
    Repo lit_repo;  // tiny.safetensors, served by the LIT engine
    put(module("a"), lit_repo.dir.file("flow.pt"));
    const int ws_port = free_port();
    ServerProcess server(args(Vendor::fastdds, domain, lit_repo.dir.str(), {"--websocket-port", std::to_string(ws_port)}));
    auto dds = lit::wire::Participant::create(loopback(Vendor::fastdds, domain));
    lit::Client lit_client(for_model(Vendor::fastdds, domain, "tiny", dds)), ts_client(for_model(Vendor::fastdds, domain, "flow", dds));
    ASSERT_TRUE(lit_client.wait_for_server(30s));
    ASSERT_TRUE(ts_client.wait_for_server(30s));
    const std::vector<unsigned> seeds = {11, 12, 13, 14};
    const auto want = pytorch_chunks("a", seeds);
    // both models at once from two robots
    std::vector<std::future<lit::InferResult>> lit_replies, ts_replies;
    std::vector<Obs> obs;
    for (unsigned s : seeds) obs.push_back(make_obs(s));
    for (const auto& o : obs) {
        lit_replies.push_back(lit_client.infer_async(o.obs));
        ts_replies.push_back(ts_client.infer_async(o.obs));
    }
    for (size_t k = 0; k < seeds.size(); ++k) {
        const auto l = lit_replies[k].get().reply;
        expect_same_chunk(l, lit_repo.policy->infer(obs[k].obs));
        EXPECT_EQ(l.version(), lit_repo.version);
        expect_chunk(ts_replies[k].get().reply, want[k]);
    }
    // the openpi WebSocket front end reaches the same TorchScript model
    lit::OpenpiClient openpi({.uri = "ws://127.0.0.1:" + std::to_string(ws_port) + "/flow", .wait = 10000ms});
    EXPECT_EQ(openpi.model().horizon(), uint32_t(horizon));
    for (size_t k = 0; k < seeds.size(); ++k) expect_chunk(openpi.infer(obs[k].obs).reply, want[k]);
}

}  // namespace
