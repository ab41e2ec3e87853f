// lit-echo: answers every policy request at once with an empty OK reply, computing nothing. It announces
// a model and a status like the server does, so lit-load measures the raw DDS round trip of the same payload with it.
//   lit-echo --vendor fastdds --cameras agentview,wrist --state-dim 8 [--summary echoed.json]
// On SIGTERM/SIGINT it prints (and --summary writes as JSON) the requests it answered per client id, so a load
// generator's robots can be told apart from outside.
#include "common.h"

#include <nlohmann/json.hpp>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>

int main(int argc, char** argv) {
    CLI::App app{"lit-echo: a responder with no model (raw DDS round trip)"};
    lit::tools::DdsFlags dds;
    dds.add(app);
    std::vector<std::string> cameras = {"agentview", "wrist"};
    uint32_t state_dim = 8;
    app.add_option("--cameras", cameras)->delimiter(',')->capture_default_str();
    app.add_option("--state-dim", state_dim)->capture_default_str();
    std::string summary;
    app.add_option("--summary", summary, "on exit, write the requests answered per client id here (JSON)");
    LIT_CLI_PARSE(app, argc, argv);

    sigset_t stop;
    sigemptyset(&stop);
    sigaddset(&stop, SIGTERM);
    sigaddset(&stop, SIGINT);
    pthread_sigmask(SIG_BLOCK, &stop, nullptr);
    try {
        const std::string id = "echo-" + std::to_string(getpid());
        auto p = lit::wire::Participant::create(dds.get());
        auto replies = p->writer<lit::msg::Reply>();
        auto control_replies = p->writer<lit::msg::ControlReply>();
        auto metadata = p->writer<lit::msg::Metadata>();
        lit::msg::ModelInfo info;
        info.name("echo"), info.version("none"), info.cameras(cameras), info.state_dim(state_dim);
        lit::msg::Metadata m;
        m.server_id(id), m.default_model("echo"), m.models({info});
        metadata->write(m);
        std::mutex mutex;
        std::map<std::string, uint64_t> per_client;
        auto requests = p->reader<lit::msg::Request>([&](const lit::msg::Request& r, const lit::wire::Guid& writer) {
            {
                std::lock_guard lock(mutex);
                ++per_client[r.client_id()];
            }
            lit::msg::Reply rep;
            rep.client_id(r.client_id()), rep.request_id(r.request_id()), rep.server_id(id), rep.model("echo"), rep.version(info.version());
            rep.status(lit::msg::OK), rep.requester(writer);
            replies->write(rep);
        });
        auto control = p->reader<lit::msg::ControlRequest>([&](const lit::msg::ControlRequest& c) {
            lit::msg::ControlReply rep;
            rep.client_id(c.client_id()), rep.request_id(c.request_id()), rep.server_id(id);
            rep.status(lit::msg::OK), rep.models({info});
            control_replies->write(rep);
        });
        std::printf("%s echoing on %s domain %d\n", id.c_str(), dds.vendor.c_str(), dds.options.domain);
        std::fflush(stdout);
        // a status every second, as lit-server does: clients take a server without one for gone
        auto status = p->writer<lit::msg::ServerStatus>();
        const timespec period{1, 0};
        do {
            lit::msg::ServerStatus st;
            st.server_id(id), st.stamp_ns(uint64_t(lit::wire::now_ns())), st.models({info});
            status->write(st);
        } while (sigtimedwait(&stop, nullptr, &period) < 0);
        requests.reset();  // no callback after this
        uint64_t total = 0;
        for (const auto& [client, n] : per_client) total += n;
        std::printf("%s echoed %llu requests from %zu clients\n", id.c_str(), (unsigned long long)total, per_client.size());
        if (!summary.empty())
            std::ofstream(summary) << nlohmann::json({{"requests", total}, {"clients", per_client}}).dump(2) << "\n";
    } catch (const std::exception& e) {
        std::fprintf(stderr, "lit-echo: %s\n", e.what());
        return 1;
    }
    return 0;
}
