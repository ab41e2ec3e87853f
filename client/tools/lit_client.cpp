// lit-client: send one observation (image files + instruction + state) to a lit-server, print the chunk.
#include "common.h"

#include <chrono>
#include <cstdio>

int main(int argc, char** argv) {
    CLI::App app{"lit-client: one request to a lit-server"};
    lit::tools::DdsFlags dds;
    dds.add(app);
    std::vector<std::string> images;
    std::string instruction, state, model;
    uint64_t seed = 0;
    int timeout_ms = 2000, wait_ms = 15000;
    app.add_option("--image", images, "camera=path.png|jpg, once per camera")->required();
    app.add_option("--instruction", instruction)->required();
    app.add_option("--state", state, "robot state, comma-separated")->required();
    app.add_option("--model", model, "model name; empty: the server's default");
    app.add_option("--seed", seed, "noise seed");
    app.add_option("--timeout-ms", timeout_ms, "per attempt")->capture_default_str();
    app.add_option("--wait-ms", wait_ms, "how long to wait for a server")->capture_default_str();
    LIT_CLI_PARSE(app, argc, argv);

    try {
        using Clock = std::chrono::steady_clock;
        const auto since = [start = Clock::now()] { return std::chrono::duration<double, std::milli>(Clock::now() - start).count(); };
        std::vector<std::vector<uint8_t>> buffers;
        const lit::Observation obs = lit::tools::observation_from_files(images, instruction, state, seed, buffers);
        lit::ClientOptions options;
        options.dds = dds.get();
        options.model = model;
        options.timeout = std::chrono::milliseconds(timeout_ms);
        lit::Client client(options);
        const double joined_ms = since();
        if (!client.wait_for_server(std::chrono::milliseconds(wait_ms))) {
            std::fprintf(stderr, "lit-client: no server on %s domain %d within %d ms\n", dds.vendor.c_str(),
                         dds.options.domain, wait_ms);
            return 3;
        }
        if (auto problem = client.check(obs); !problem.empty()) {
            std::fprintf(stderr, "lit-client: observation refused before sending: %s\n", problem.c_str());
            return 2;
        }
        const double found_ms = since();
        const lit::InferResult r = client.infer(obs);
        const double answered_ms = since();
        const auto& rep = r.reply;
        if (!r.ok()) {
            std::fprintf(stderr, "lit-client: %s: %s\n", lit::wire::to_string(rep.status()), rep.message().c_str());
            return 2;
        }
        if (!rep.message().empty()) std::fprintf(stderr, "lit-client: warning: %s\n", rep.message().c_str());
        std::printf("%s version %s from %s: chunk %u x %u\n", rep.model().c_str(), rep.version().c_str(),
                    rep.server_id().c_str(), rep.horizon(), rep.action_dim());
        for (uint32_t h = 0; h < rep.horizon(); ++h) {
            std::printf("  a[%u] =", h);
            for (uint32_t a = 0; a < rep.action_dim(); ++a) std::printf(" %+.4f", rep.actions()[h * rep.action_dim() + a]);
            std::printf("\n");
        }
        if (!rep.goal_pose().empty()) {
            std::printf("  g_hat =");
            for (float g : rep.goal_pose()) std::printf(" %+.4f", g);
            std::printf("\n");
        }
        const auto& t = rep.timings();
        std::printf("round trip %.2f ms (attempts %d): queue %.2f, preprocess %.2f, inference %.2f ms, batch %u\n",
                    r.latency_ms, r.attempts, t.queue_ms(), t.preprocess_ms(), t.inference_ms(), t.batch_size());
        // discovery cost as a robot starting up sees it (docs/serving.md, "Discovery")
        std::printf("first answer %.0f ms after start: participant %.0f ms, server found (answered a ping) %.0f ms\n",
                    answered_ms, joined_ms, found_ms);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "lit-client: %s\n", e.what());
        return 1;
    }
    return 0;
}
