// loopback.h - what the server integration tests share: loopback-only DDS options, tiny checkpoints,
// observations that own their bytes, and lit-server run as a child process.
#pragma once

#include "lit/client.h"
#include "lit/policy.h"
#include "registry.h"
#include "../tool_run.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace lit::test {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using wire::Vendor;

inline const std::vector<std::string> vocab = {"<unk>", "pick", "up", "the", "red", "cube", "place", "plate"};

inline ModelConfig tiny_config() {
    ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 2, c.mlp_ratio = 2;
    c.image_size = 16, c.patch_size = 8, c.max_lang_tokens = 8;
    c.horizon = 4, c.n_latents = 8, c.n_goal_tokens = 2, c.flow_steps = 3;
    return c;
}

// the loopback configs of configs/qos (tests run in the source tree), no DDS Security.
inline wire::Options loopback(wire::Vendor vendor, int domain) {
    return {.vendor = vendor,
            .domain = domain,
            .fastdds_profiles = "configs/qos/fastdds_loopback.xml",
            .cyclone_config = "configs/qos/cyclone_loopback.xml",
            .security_enclave = ""};
}

// an observation owning its image bytes (not copyable: the spans point into bytes).
struct Obs {
    std::vector<std::vector<uint8_t>> bytes;
    Observation obs;
    Obs() = default;
    Obs(const Obs&) = delete;
    Obs(Obs&&) = default;
};

inline Obs make_obs(unsigned seed, int side = 16) {
    Obs o;
    std::mt19937 rng(seed);
    for (int c = 0; c < 2; ++c) {
        std::vector<uint8_t> px(size_t(side) * side * 3);
        for (auto& p : px) p = uint8_t(rng());
        o.bytes.push_back(std::move(px));
    }
    o.obs.images = {{"agentview", ImageEncoding::raw_rgb8, side, side, o.bytes[0]},
                    {"wrist", ImageEncoding::raw_rgb8, side, side, o.bytes[1]}};
    o.obs.instruction = seed % 2 ? "pick up the red cube" : "place the cube on the plate";
    o.obs.state = {0.01f * float(seed % 50), -0.2f, 0.3f, 0.0f, 0.5f, -0.1f, 0.04f, -0.04f};
    o.obs.seed = 1000 + seed;
    return o;
}

// the reply carries what the engine gives for the same observation and seed (batched: within 1e-4).
inline void expect_same_chunk(const msg::Reply& r, const ActionChunk& want) {
    ASSERT_EQ(r.status(), msg::OK) << r.message();
    ASSERT_EQ(int(r.horizon()), want.horizon);
    ASSERT_EQ(int(r.action_dim()), want.action_dim);
    ASSERT_EQ(r.actions().size(), want.actions.size());
    for (size_t i = 0; i < want.actions.size(); ++i) ASSERT_NEAR(r.actions()[i], want.actions[i], 1e-4f) << "action " << i;
    ASSERT_EQ(r.goal_pose().size(), want.goal_pose.size());
    for (size_t i = 0; i < want.goal_pose.size(); ++i) ASSERT_NEAR(r.goal_pose()[i], want.goal_pose[i], 1e-4f);
}

// lit-server (or another tool) as a child process; killed (SIGKILL) if still running at the end.
class ServerProcess {
public:
    explicit ServerProcess(std::vector<std::string> args, const std::string& binary = LIT_SERVER_BIN) {
        // servers run side by side under ctest -j: no HTTP port unless the test asks for one
        if (binary == LIT_SERVER_BIN && std::find(args.begin(), args.end(), "--http-port") == args.end())
            args.insert(args.end(), {"--http-port", "0"});
        // the tests compare served chunks with the engine's fp32 ones; the shipped config's `precision: auto`
        // serves bf16 where the CPU has it, so they pin fp32 unless they name a precision themselves (the bf16
        // path through the server: Server.Bf16ServesTheEnginesBf16Chunks)
        const bool names_precision = std::any_of(args.begin(), args.end(), [](const std::string& a) { return a.find("precision") != std::string::npos; });
        if (binary == LIT_SERVER_BIN && !names_precision) args.insert(args.end(), {"--set", "models.precision=fp32"});
        args.insert(args.begin(), binary);
        std::vector<char*> argv;  // built before fork: the child only execs
        for (auto& a : args) argv.push_back(a.data());
        argv.push_back(nullptr);
        const pid_t parent = getpid();
        pid_ = fork();
        if (pid_ == 0) {
            // dies with the test (the forking thread, in fact: create servers on the test's own thread): a test
            // that aborts (a failed assertion in a sanitizer build) leaves no server behind holding ctest's
            // output pipe open until the timeout
            prctl(PR_SET_PDEATHSIG, SIGKILL);
            if (getppid() != parent) _exit(127);
            execv(argv[0], argv.data());
            _exit(127);
        }
    }
    ~ServerProcess() {
        if (pid_ > 0) stop(SIGKILL);
    }
    ServerProcess(const ServerProcess&) = delete;
    ServerProcess& operator=(const ServerProcess&) = delete;
    // sends sig (0: none, just wait for the exit) and returns the exit status (-1 for a signal death).
    int stop(int sig) {
        if (sig) kill(pid_, sig);
        int status = 0;
        waitpid(pid_, &status, 0);
        pid_ = -1;
        if (sig == SIGKILL) std::system("fastdds shm clean > /dev/null 2>&1");  // segments of the dead process
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    bool running() const { return pid_ > 0 && waitpid(pid_, nullptr, WNOHANG) == 0; }
    pid_t pid() const { return pid_; }

private:
    pid_t pid_ = -1;
};

// threads of a test, stopped and joined whenever the test leaves (an assertion included).
struct ThreadGroup {
    std::atomic<bool> stop{false};
    std::vector<std::thread> threads;
    template <class F> void add(F&& f) { threads.emplace_back(std::forward<F>(f)); }
    void join() {
        stop = true;
        for (auto& t : threads)
            if (t.joinable()) t.join();
    }
    ~ThreadGroup() { join(); }
};

// a fresh folder, removed at the end; several in one test each get their own.
class TempDir {
public:
    TempDir() {
        static std::atomic<int> made{0};
        path_ = fs::temp_directory_path() / ("lit_it_" + std::to_string(getpid()) + "_" +
                                             ::testing::UnitTest::GetInstance()->current_test_info()->name() + "_" +
                                             std::to_string(made++));
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~TempDir() { fs::remove_all(path_); }
    std::string file(const std::string& name) const { return (path_ / name).string(); }
    std::string str() const { return path_.string(); }

private:
    fs::path path_;
};

inline std::string vendor_name(Vendor v) { return wire::to_string(v); }

// a repository with tiny.safetensors and the engine for it.
struct Repo {
    TempDir dir;
    std::string path = dir.file("tiny.safetensors");
    std::shared_ptr<const Policy> policy;
    std::string version;
    explicit Repo(uint64_t seed = 1) {
        write_random_checkpoint(path, tiny_config(), vocab, seed);
        policy = Policy::load(path);
        version = server::content_hash(path);
    }
};

inline std::vector<std::string> server_args(Vendor v, int domain, const Repo& repo, std::vector<std::string> extra = {}) {
    std::vector<std::string> a = {"--config",     "configs/server.yaml", "--vendor",  vendor_name(v),
                                  "--domain",     std::to_string(domain), "--repository", repo.dir.str(),
                                  "--log-level", "warn"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
}

inline ClientOptions client_options(Vendor v, int domain, std::chrono::milliseconds timeout = 5000ms) {
    ClientOptions o;
    o.dds = loopback(v, domain);
    o.timeout = timeout;
    o.max_attempts = 1;
    return o;
}

// polls pred every 10 ms until it holds or timeout passes; says whether it held.
// a TCP port nothing listens on now (the kernel's pick), for a server started next (WebSocket front end)
inline int free_port() {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET, a.sin_addr.s_addr = htonl(INADDR_LOOPBACK), a.sin_port = 0;
    socklen_t n = sizeof a;
    bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
    close(fd);
    return ntohs(a.sin_port);
}

inline bool eventually(const std::function<bool()>& pred, std::chrono::milliseconds timeout = 30000ms) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (!pred()) {
        if (std::chrono::steady_clock::now() >= until) return false;
        std::this_thread::sleep_for(10ms);
    }
    return true;
}

// resident memory of a process in KiB (VmRSS in /proc/<pid>/status); 0 when unreadable.
inline long rss_kib(pid_t pid) {
    std::ifstream in("/proc/" + std::to_string(pid) + "/status");
    std::string key;
    long kib = 0;
    while (in >> key)
        if (key == "VmRSS:" && in >> kib) return kib;
    return 0;
}

// raw requests on the request topic, with hand-made ids and deadlines, and the replies to them (addressed to id
// and to this peer's writer, as lit::Client keeps them). An empty id makes an observer: it keeps every reply on
// the topic, whoever it is for.
struct RawPeer {
    std::string id;
    std::shared_ptr<wire::Participant> dds;
    std::unique_ptr<wire::Writer<msg::Request>> writer;
    std::mutex mutex;
    std::condition_variable cv;
    std::map<uint64_t, msg::Reply> replies;  // ours, by request id
    std::vector<msg::Reply> all;             // observer only: every reply, in arrival order
    std::unique_ptr<wire::RawReader> reader;
    static constexpr uint64_t first_ping_id = uint64_t(1) << 63;  // above every id a test sends
    bool pinged = false;
    std::string ping_client() const { return id.empty() ? "raw-observer" : id; }
    explicit RawPeer(std::shared_ptr<wire::Participant> p, std::string client_id = "raw")
        : id(std::move(client_id)), dds(std::move(p)) {
        writer = dds->writer<msg::Request>();
        reader = dds->reader<msg::Reply>([this](const msg::Reply& r) {
            std::lock_guard lock(mutex);
            const bool ours = r.requester() == writer->guid();
            if (r.request_id() >= first_ping_id) pinged |= ours && r.client_id() == ping_client();  // not counted
            else if (id.empty()) all.push_back(r);
            else if (ours && r.client_id() == id) replies[r.request_id()] = r;
            cv.notify_all();
        });
    }
    // matched both ways. Our side seeing the server's endpoints does not mean the server sees ours: a reply the
    // server writes before its writer has matched our reader never comes (a volatile writer keeps nothing for
    // late readers), so, like lit::Client::wait_for_server, ping until the server answers.
    bool matched(std::chrono::milliseconds timeout = 10000ms) {
        const auto until = std::chrono::steady_clock::now() + timeout;
        if (!eventually([&] { return writer->matched() >= 1 && reader->matched() >= 1; }, timeout)) return false;
        for (uint64_t ping_id = first_ping_id; std::chrono::steady_clock::now() < until; ++ping_id) {
            msg::Request r;  // no inputs: a ping (server/request.h is_ping)
            r.client_id(ping_client());
            r.request_id(ping_id);
            writer->write(r);
            std::unique_lock lock(mutex);
            if (cv.wait_for(lock, 100ms, [&] { return pinged; })) return true;
        }
        return false;
    }
    void send(uint64_t request_id, const Obs& o, int64_t deadline_ns = 0, const std::string& model = "") {
        msg::Request r;
        r.client_id(id);
        r.request_id(request_id);
        r.model(model);
        for (const auto& img : o.obs.images) {
            msg::Image m;
            m.camera(img.camera);
            m.encoding(msg::RAW_RGB8);
            m.width(uint32_t(img.width)), m.height(uint32_t(img.height));
            m.data(std::vector<uint8_t>(img.bytes.begin(), img.bytes.end()));
            r.images().push_back(m);
        }
        r.state(o.obs.state);
        r.instruction(o.obs.instruction);
        r.seed(o.obs.seed);
        r.deadline_ns(deadline_ns);
        writer->write(r);
    }
    std::optional<msg::Reply> wait(uint64_t request_id, std::chrono::seconds timeout = 30s) {
        std::unique_lock lock(mutex);
        if (!cv.wait_for(lock, timeout, [&] { return replies.count(request_id) > 0; })) return std::nullopt;
        return replies[request_id];
    }
    // waits until n replies (observer: on the whole topic) have come
    bool wait_count(size_t n, std::chrono::seconds timeout = 30s) {
        std::unique_lock lock(mutex);
        return cv.wait_for(lock, timeout, [&] { return (id.empty() ? all.size() : replies.size()) >= n; });
    }
};

}  // namespace lit::test
