// test_operator: what an operator meets running lit-server (issue 42): a port already served or really taken is
// refused with a message naming it and its flag, never an abort; an unloaded model loads again from its own file,
// and refusals name paths valid from the client's side; the shipped config starts without an error line; an
// unknown path or camera is answered with the valid ones.
#include "loopback.h"

#include <httplib.h>

namespace {

using namespace lit::test;
namespace msg = lit::msg;

// 127.0.0.1:port listened on by a plain socket (no SO_REUSEPORT), for as long as it lives: the port is taken
class HeldPort {
public:
    explicit HeldPort(int port) : fd_(socket(AF_INET, SOCK_STREAM, 0)) {
        sockaddr_in a{};
        a.sin_family = AF_INET, a.sin_addr.s_addr = htonl(INADDR_LOOPBACK), a.sin_port = htons(uint16_t(port));
        held_ = bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 && listen(fd_, 4) == 0;
    }
    ~HeldPort() { close(fd_); }
    bool held() const { return held_; }

private:
    int fd_;
    bool held_ = false;
};

// something accepts TCP connections on 127.0.0.1:port
bool accepts(int port) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET, a.sin_addr.s_addr = htonl(INADDR_LOOPBACK), a.sin_port = htons(uint16_t(port));
    const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    close(fd);
    return ok;
}

std::string shell_words(const std::vector<std::string>& args) {
    std::string s;
    for (const auto& a : args) s += " '" + a + "'";
    return s;
}

// lit-server that must refuse to start: its exit status and output (stopped after 60 s if it serves instead: 124)
ToolRun refused_server(const std::vector<std::string>& args) {
    return run_tool("timeout -s TERM 60 " + std::string(LIT_SERVER_BIN) + shell_words(args));
}

// lit-server started until it logs that it is ready (at most 60 s), then stopped with SIGTERM: what it logged
std::string log_until_ready(const std::vector<std::string>& args, const TempDir& dir) {
    const std::string log = dir.file("server.log");
    run_tool("(" + std::string(LIT_SERVER_BIN) + shell_words(args) + " > " + log + " 2>&1 & p=$!; for i in $(seq 600); do " +
             "grep -q ' ready on ' " + log + " && break; sleep 0.1; done; kill -TERM $p; wait $p)");
    std::ifstream in(log);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void expect_refusal_naming(const ToolRun& r, const std::string& where, const std::string& flag) {
    EXPECT_EQ(r.status, 1) << r.out;
    EXPECT_NE(r.out.find(where), std::string::npos) << r.out;
    EXPECT_NE(r.out.find(flag), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("terminate called"), std::string::npos) << r.out;
}

}  // namespace

// cpp-httplib sets SO_REUSEPORT on its listening socket, so a second server's bind used to succeed and the two
// shared the port (requests reached either); a second WebSocket front end on a served port used to abort (134)
TEST(Ports, ASecondServerOnAServedPortIsRefused) {
    constexpr int domain = 211;
    Repo repo;
    const int http = free_port(), websocket = free_port();
    ServerProcess first(server_args(Vendor::fastdds, domain, repo,
                                    {"--http-port", std::to_string(http), "--websocket-port", std::to_string(websocket)}));
    ASSERT_TRUE(eventually([&] { return accepts(http) && accepts(websocket); }, 60000ms));
    expect_refusal_naming(refused_server(server_args(Vendor::fastdds, domain, repo, {"--http-port", std::to_string(http)})),
                          "127.0.0.1:" + std::to_string(http), "--http-port");
    expect_refusal_naming(refused_server(server_args(Vendor::fastdds, domain, repo,
                                                     {"--http-port", "0", "--websocket-port", std::to_string(websocket)})),
                          "127.0.0.1:" + std::to_string(websocket), "--websocket-port");
    EXPECT_TRUE(first.running());
}

// a port held by another program: the server said "ready", then "terminate called without an active exception"
TEST(Ports, APortHeldByAPlainSocketIsRefusedWithoutAnAbort) {
    constexpr int domain = 212;
    Repo repo;
    const int port = free_port();
    const HeldPort held(port);
    ASSERT_TRUE(held.held());
    const auto r = refused_server(server_args(Vendor::fastdds, domain, repo, {"--http-port", std::to_string(port)}));
    expect_refusal_naming(r, "cannot serve HTTP on 127.0.0.1:" + std::to_string(port), "--http-port");
    EXPECT_EQ(r.out.find(" ready on "), std::string::npos) << r.out;  // refused before it said it serves
}

// an unknown path was an empty 404: its body names what is served
TEST(Http, AnUnknownPathIsAnsweredWithTheEndpoints) {
    constexpr int domain = 215;
    Repo repo;
    const int port = free_port();
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--http-port", std::to_string(port)}));
    ASSERT_TRUE(eventually([&] { return accepts(port); }, 60000ms));
    httplib::Client http("127.0.0.1", port);
    const auto res = http.Get("/v1/model");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 404);
    EXPECT_EQ(res->body, "no endpoint '/v1/model'; served: /healthz /readyz /metrics /v1/models\n");
}

// a request naming a camera the model lacks is refused with the cameras it has (it named only the bad one)
TEST(Requests, AnUnknownCameraIsRefusedWithTheModelsCameras) {
    constexpr int domain = 216;
    Repo repo;
    ServerProcess server(server_args(Vendor::fastdds, domain, repo));
    RawPeer peer(lit::wire::Participant::create(loopback(Vendor::cyclone, domain)));
    ASSERT_TRUE(peer.matched(60000ms));
    Obs o = make_obs(1);
    o.obs.images[1].camera = "top";
    peer.send(1, o);
    const auto reply = peer.wait(1);
    ASSERT_TRUE(reply);
    EXPECT_EQ(reply->status(), msg::INVALID_ARGUMENT);
    EXPECT_EQ(reply->message(), "unknown camera 'top' (the model's cameras: agentview, wrist)");
}

// a --model checkpoint outside the repository, unloaded, loads again from its own file; refusals name the
// repository as the client can use it (absolute, not relative to the server's working directory) and what is in it
TEST(Control, AnUnloadedModelLoadsAgainAndRefusalsNameAbsolutePaths) {
    constexpr int domain = 213;
    Repo repo;  // the repository, holding tiny
    TempDir outside;
    const std::string own = outside.file("own.safetensors");
    lit::write_random_checkpoint(own, tiny_config(), vocab, 2);
    const std::string relative = fs::relative(repo.dir.str()).string(), absolute = fs::canonical(repo.dir.str()).string();
    ServerProcess server({"--config", "configs/server.yaml", "--vendor", "fastdds", "--domain", std::to_string(domain),
                          "--repository", relative, "--model", "default=" + own, "--log-level", "warn"});
    const std::string admin = std::string(LIT_ADMIN_BIN) + " --vendor fastdds --domain " + std::to_string(domain);

    auto r = run_tool(admin + " unload default");
    ASSERT_EQ(r.status, 0) << r.out;
    r = run_tool(admin + " load default");
    EXPECT_EQ(r.status, 0) << r.out;
    EXPECT_NE(r.out.find("loaded default"), std::string::npos) << r.out;
    r = run_tool(admin + " unload tiny");  // a repository model too
    ASSERT_EQ(r.status, 0) << r.out;
    r = run_tool(admin + " load tiny");
    EXPECT_EQ(r.status, 0) << r.out;

    r = run_tool(admin + " load nosuch");  // nothing of that name anywhere
    EXPECT_EQ(r.status, 2) << r.out;
    EXPECT_NE(r.out.find(absolute), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("holds tiny"), std::string::npos) << r.out;  // what the repository holds
    EXPECT_EQ(r.out.find("old version keeps serving"), std::string::npos) << r.out;  // there is none
    r = run_tool(admin + " load other --path " + own);  // outside the repository: how to copy it in
    EXPECT_EQ(r.status, 2) << r.out;
    EXPECT_NE(r.out.find("cp " + own + " " + absolute + "/"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find(" " + relative), std::string::npos) << r.out;
}

// configs/server.yaml names the repository models/repo: a fresh clone has it (empty), so nothing is refused
TEST(Startup, TheShippedConfigStartsWithoutAnErrorLine) {
    constexpr int domain = 214;
    TempDir dir;
    const std::string checkpoint = dir.file("default.safetensors");
    lit::write_random_checkpoint(checkpoint, tiny_config(), vocab, 3);
    const std::string log = log_until_ready({"--config", "configs/server.yaml", "--domain", std::to_string(domain),
                                             "--http-port", "0", "--model", "default=" + checkpoint}, dir);
    EXPECT_NE(log.find(" ready on "), std::string::npos) << log;
    EXPECT_EQ(log.find("[error]"), std::string::npos) << log;
    EXPECT_EQ(log.find("[critical]"), std::string::npos) << log;
}
