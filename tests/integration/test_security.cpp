// test_security: lit-server in secure mode (DDS Security) with a keystore made by scripts/make_keystore.sh.
// Authenticated clients get the engine's replies; participants without security, and identities of another
// CA, see and change nothing; a lit-client identity cannot control models, lit-admin can; instructions do not
// cross loopback in clear.
#include "loopback.h"
#include "registry.h"

#include <arpa/inet.h>
#include <linux/if_packet.h>
#include <net/ethernet.h>
#include <net/if.h>
#include <sys/socket.h>

#include <cstdio>
#include <cstring>
#include <string_view>
#include <thread>

namespace {

using namespace std::chrono_literals;
using namespace lit::test;
using lit::wire::Vendor;
namespace msg = lit::msg;

// the trusted keystore and a stranger's (its own CAs), made once per test process.
struct Keystores {
    TempDir dir;
    std::string trusted = dir.file("keystore"), stranger = dir.file("stranger");
    Keystores() {
        const std::string script = std::string(LIT_SOURCE_DIR) + "/scripts/make_keystore.sh ";
        EXPECT_EQ(std::system((script + trusted + " > /dev/null").c_str()), 0);
        EXPECT_EQ(std::system((script + stranger + " lit-client lit-admin > /dev/null").c_str()), 0);
    }
    std::string enclave(const std::string& id) const { return trusted + "/enclaves/" + id; }
};

struct Pairing {
    Vendor server, client;
    int index;
};

class Secure : public ::testing::TestWithParam<Pairing> {
protected:
    Keystores keys;
    Repo repo{1};
    int domain = -1;  // 140-145: one per test and pairing, so ctest -j works

    ServerProcess start_server(int test) {
        const Pairing p = GetParam();
        domain = 140 + 2 * test + p.index;
        return ServerProcess(server_args(p.server, domain, repo, {"--security-enclave", keys.enclave("lit-server")}));
    }
    // enclave empty: no security at all.
    lit::ClientOptions options(const std::string& enclave, std::chrono::milliseconds timeout = 5000ms) const {
        lit::ClientOptions o = client_options(GetParam().client, domain, timeout);
        o.dds.security_enclave = enclave;
        return o;
    }
};

// ---- an authenticated client ----

TEST_P(Secure, AuthenticatedClientGetsTheEnginesReplies) {
    auto server = start_server(0);
    lit::Client client(options(keys.enclave("lit-client")));
    ASSERT_TRUE(client.wait_for_server(20s));
    const auto info = client.model_info();
    ASSERT_TRUE(info);
    EXPECT_EQ(info->version(), repo.version);
    for (unsigned seed = 1; seed <= 3; ++seed) {
        const Obs o = make_obs(seed);
        expect_same_chunk(client.infer(o.obs).reply, repo.policy->infer(o.obs));
    }
    const Obs big = make_obs(7, 256);  // fragmented samples are encrypted too
    expect_same_chunk(client.infer(big.obs).reply, repo.policy->infer(big.obs));
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

// ---- strangers: no security at all, or an identity from an untrusted CA ----

// a stranger process (tests/integration/stranger.cpp) listening, and sending with send, for ms; get() is
// the number of samples it read, -1 when it failed.
class Stranger {
public:
    Stranger(Vendor v, int domain, const std::string& enclave, int ms, bool send)
        : out_(popen((std::string(LIT_STRANGER_BIN) + " " + vendor_name(v) + " " + std::to_string(domain) + " " +
                      (enclave.empty() ? "-" : enclave) + " " + std::to_string(ms) + (send ? " send" : ""))
                         .c_str(),
                     "r")) {}
    ~Stranger() {
        if (out_) pclose(out_);
    }
    int get() {
        // Fast DDS logs to stdout as well: the count is the line "heard N"
        int heard = -1;
        char line[512];
        while (out_ && std::fgets(line, sizeof line, out_))
            if (std::strncmp(line, "heard ", 6) == 0) heard = std::atoi(line + 6);
        const int rc = out_ ? pclose(out_) : -1;
        out_ = nullptr;
        return rc == 0 ? heard : -1;
    }

private:
    FILE* out_;
};

TEST_P(Secure, StrangersSeeNothingAndChangeNothing) {
    auto server = start_server(1);
    const Vendor v = GetParam().client;
    lit::Client client(options(keys.enclave("lit-client")));
    ASSERT_TRUE(client.wait_for_server(20s));

    // while an authenticated client works, a participant without security and one with admin rights from
    // the wrong CAs listen and send requests and UNLOADs; a trusted listener shows that listening works
    constexpr int ms = 4000;
    Stranger plain(v, domain, "", ms, true), rogue(v, domain, keys.stranger + "/enclaves/lit-admin", ms, true);
    Stranger friendly(v, domain, keys.enclave("lit-client"), ms, false);
    int n = 0;
    for (auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms); std::chrono::steady_clock::now() < until; ++n) {
        const Obs o = make_obs(unsigned(n));
        expect_same_chunk(client.infer(o.obs).reply, repo.policy->infer(o.obs));
        std::this_thread::sleep_for(50ms);
    }
    EXPECT_EQ(plain.get(), 0) << "a participant without security read lit traffic";
    EXPECT_EQ(rogue.get(), 0) << "an identity of an untrusted CA read lit traffic";
    EXPECT_GT(friendly.get(), 2) << "the trusted listener heard nothing: the check above proves nothing";

    // the server counted only the authenticated client's requests and still serves the same model
    std::this_thread::sleep_for(1200ms);  // a status goes out every second
    const auto servers = client.servers();
    ASSERT_EQ(servers.size(), 1u);
    const auto status = client.status(servers[0]);
    ASSERT_TRUE(status);
    uint64_t replies = 0;
    for (auto c : status->counts()) replies += c;
    EXPECT_EQ(replies, uint64_t(n));
    ASSERT_EQ(status->models().size(), 1u);
    EXPECT_EQ(status->models()[0].version(), repo.version);
}

// ---- model control: lit-admin only ----

TEST_P(Secure, OnlyTheAdminIdentitySwapsModels) {
    auto server = start_server(2);
    const std::string v2_path = repo.dir.file("v2.bin");
    lit::write_random_checkpoint(v2_path, tiny_config(), vocab, 2);
    const std::string v2 = lit::server::content_hash(v2_path);

    // a client identity may not even make the control writer: its own access control refuses it
    lit::Client client(options(keys.enclave("lit-client")));
    ASSERT_TRUE(client.wait_for_server(20s));
    EXPECT_THROW(client.control(msg::LOAD, "tiny", v2_path, 2000ms), std::runtime_error);
    const Obs o = make_obs(3);
    expect_same_chunk(client.infer(o.obs).reply, repo.policy->infer(o.obs));  // inference still works

    // lit-admin, a process of its own: Cyclone keeps one security configuration per process and domain
    const auto admin = [&](const std::string& identity) {
        const std::string cmd = std::string(LIT_ADMIN_BIN) + " --vendor " + vendor_name(GetParam().client) +
                                " --domain " + std::to_string(domain) + " --security-enclave " +
                                keys.enclave(identity) + " load tiny --path " + v2_path + " > /dev/null 2>&1";
        const int rc = std::system(cmd.c_str());
        return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    };
    EXPECT_EQ(admin("lit-client"), 1);  // refused locally, before anything is sent
    EXPECT_EQ(client.model_info()->version(), repo.version);
    EXPECT_EQ(admin("lit-admin"), 0);
    for (int i = 0; i < 100 && client.model_info()->version() != v2; ++i) std::this_thread::sleep_for(50ms);
    EXPECT_EQ(client.model_info()->version(), v2);
    expect_same_chunk(client.infer(o.obs).reply, lit::Policy::load(v2_path)->infer(o.obs));
}

// across vendors only the pairings that work: see SecureCrossVendor below
INSTANTIATE_TEST_SUITE_P(Vendors, Secure,
                         ::testing::Values(Pairing{Vendor::fastdds, Vendor::fastdds, 0},
                                           Pairing{Vendor::cyclone, Vendor::cyclone, 1}),
                         [](const auto& info) {
                             return vendor_name(info.param.server) + "_server_" + vendor_name(info.param.client) +
                                    "_client";
                         });

// ---- across vendors ----
// The participant with the lower GUID starts the handshake, and with DDS Security the first 47 bits of a GUID
// hash the certificate's subject, so who starts is fixed per pair of identities: here lit-admin < lit-server <
// lit-client. Cyclone offers ECDH and all works. Fast DDS 2.9.1 offers DH+MODP-2048-256 with a public key
// encoding Cyclone 0.10.2 cannot read ("Failed to convert octet sequence to ASN1 integer"; eProsima/Fast-DDS#3802,
// eclipse-cyclonedds/cyclonedds#1547), and those two never meet.

// a secure server and one client of the given identity in this process.
struct SecurePair {
    Keystores keys;
    Repo repo{1};
    ServerProcess server;
    lit::ClientOptions options;
    std::unique_ptr<lit::Client> client;
    SecurePair(Vendor server_vendor, Vendor client_vendor, const std::string& identity, int domain)
        : server(server_args(server_vendor, domain, repo, {"--security-enclave", keys.enclave("lit-server")})),
          options([&] {
              lit::ClientOptions o = client_options(client_vendor, domain, 2000ms);
              o.dds.security_enclave = keys.enclave(identity);
              return o;
          }()),
          client(std::make_unique<lit::Client>(options)) {}
    // the client finds the server, or a second client, on a fresh participant, does. Across vendors a handshake
    // was seen to stall beside other load (1 in 12 runs, the Fast DDS side logging "No key material yet"
    // for the whole 20 s); the pairing works when a fresh handshake does, and fails when neither does.
    bool discovered() {
        if (client->wait_for_server(20s)) return true;
        std::printf("domain %d: the first handshake stalled for 20 s; a second one, on a fresh participant\n",
                    options.dds.domain);
        client.reset();
        client = std::make_unique<lit::Client>(options);
        return client->wait_for_server(20s);
    }
};

TEST(SecureCrossVendor, WorksWhereCycloneStartsTheHandshake) {
    {
        SecurePair x(Vendor::cyclone, Vendor::fastdds, "lit-client", 146);  // cyclone server < fastdds client
        ASSERT_TRUE(x.discovered());
        const Obs o = make_obs(5);
        expect_same_chunk(x.client->infer(o.obs).reply, x.repo.policy->infer(o.obs));
    }
    SecurePair x(Vendor::fastdds, Vendor::cyclone, "lit-admin", 147);  // cyclone admin < fastdds server
    ASSERT_TRUE(x.discovered());
    const auto replies = x.client->control(msg::LIST, "", "", 5000ms);
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].models().at(0).version(), x.repo.version);
}

// a known bug of the libraries, asserted so that an upgrade that fixes it shows up here (then move the
// cross-vendor pairings into Vendors/Secure and update docs/serving.md).
TEST(SecureCrossVendor, FailsWhereFastDdsStartsTheHandshake) {
    SecurePair x(Vendor::fastdds, Vendor::cyclone, "lit-client", 148);  // fastdds server < cyclone client
    // the server is up and admits this identity: a Fast DDS client holding the same keys gets an answer
    lit::ClientOptions o = client_options(Vendor::fastdds, 148, 2000ms);
    o.dds.security_enclave = x.keys.enclave("lit-client");
    lit::Client same_vendor(o);
    ASSERT_TRUE(same_vendor.wait_for_server(20s));
    const Obs obs = make_obs(6);
    expect_same_chunk(same_vendor.infer(obs.obs).reply, x.repo.policy->infer(obs.obs));
    // while it serves, the Cyclone DDS client's handshake never completes
    EXPECT_FALSE(x.client->wait_for_server(5s));
}

// ---- on the wire ----

// counts the loopback packets holding a marker, and those holding a probe, while it lives (a raw socket: root
// or CAP_NET_RAW).
class Sniffer {
public:
    Sniffer(std::string probe, std::string marker)
        : probe_(std::move(probe)), marker_(std::move(marker)), fd_(socket(AF_PACKET, SOCK_RAW, htons(ETH_P_ALL))) {
        if (fd_ < 0) return;
        sockaddr_ll lo{};
        lo.sll_family = AF_PACKET;
        lo.sll_protocol = htons(ETH_P_ALL);
        lo.sll_ifindex = int(if_nametoindex("lo"));
        const timeval poll{0, 100000};
        setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &poll, sizeof poll);
        const int buffer = 64 << 20;  // other tests' large samples on lo would overflow the default and drop packets
        setsockopt(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &buffer, sizeof buffer);
        if (bind(fd_, reinterpret_cast<const sockaddr*>(&lo), sizeof lo) != 0) return;
        thread_ = std::thread([this] {
            std::vector<char> buf(1 << 16);
            while (!stop_) {
                const ssize_t n = recv(fd_, buf.data(), buf.size(), 0);
                if (n <= 0) continue;
                ++packets;
                const std::string_view p(buf.data(), size_t(n));
                probes += p.find(probe_) != std::string_view::npos;
                hits += p.find(marker_) != std::string_view::npos;
            }
        });
    }
    ~Sniffer() {
        stop_ = true;
        if (thread_.joinable()) thread_.join();
        if (fd_ >= 0) close(fd_);
    }
    bool ok() const { return thread_.joinable(); }
    std::atomic<int> packets{0}, probes{0}, hits{0};

private:
    std::string probe_, marker_;
    int fd_;
    std::atomic<bool> stop_{false};
    std::thread thread_;
};

// Cyclone, as a server or a client, goes over UDP on loopback (Fast DDS to Fast DDS would use shared memory).
TEST(SecureWire, NoInstructionInClearOnLoopback) {
    const std::string probe = "lit-clear-probe", marker = "zebra-crossing-marker";
    Sniffer sniff(probe, marker);
    if (!sniff.ok()) GTEST_SKIP() << "no raw socket on lo (needs root or CAP_NET_RAW)";
    {  // the sniffer sees a probe sent in clear
        const int fd = socket(AF_INET, SOCK_DGRAM, 0);
        sockaddr_in to{};
        to.sin_family = AF_INET;
        to.sin_port = htons(9);
        to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        for (int i = 0; i < 200 && sniff.probes == 0; ++i) {
            sendto(fd, probe.data(), probe.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
            std::this_thread::sleep_for(10ms);
        }
        close(fd);
        ASSERT_GT(sniff.probes, 0);
    }
    SecurePair x(Vendor::cyclone, Vendor::cyclone, "lit-client", 149);
    ASSERT_TRUE(x.discovered());
    const int before = sniff.packets;
    Obs o = make_obs(2);
    o.obs.instruction = "pick up the " + marker;
    for (int i = 0; i < 20; ++i) expect_same_chunk(x.client->infer(o.obs).reply, x.repo.policy->infer(o.obs));
    EXPECT_GE(sniff.packets - before, 40);  // 20 requests and 20 replies went by
    EXPECT_EQ(sniff.hits, 0) << "the instruction crossed loopback in clear";
}

// ---- the enclave itself ----

TEST(SecureOptions, AMissingEnclaveFileIsNamed) {
    TempDir dir;
    for (Vendor v : {Vendor::fastdds, Vendor::cyclone}) {
        auto o = loopback(v, 152);
        o.security_enclave = dir.str();
        try {
            lit::wire::Participant::create(o);
            ADD_FAILURE() << vendor_name(v) << " made a participant without an enclave";
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find("identity_ca.cert.pem"), std::string::npos) << e.what();
        }
    }
}

}  // namespace
