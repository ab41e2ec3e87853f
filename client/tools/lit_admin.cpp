// lit-admin: list the models of every live server, load or swap a checkpoint, unload a model.
//   lit-admin list
//   lit-admin load small --path models/new.safetensors     (swap; no --path: reload its file)
//   lit-admin unload small
#include "common.h"

#include <cstdio>

int main(int argc, char** argv) {
    CLI::App app{"lit-admin: model control of lit-server replicas"};
    lit::tools::DdsFlags dds;
    dds.add(app);
    int timeout_ms = 10000, wait_ms = 15000;
    app.add_option("--timeout-ms", timeout_ms, "how long to collect replies")->capture_default_str();
    app.add_option("--wait-ms", wait_ms, "how long to wait for servers")->capture_default_str();
    std::string model, path;
    auto* list = app.add_subcommand("list", "models and versions of every server");
    auto* load = app.add_subcommand("load", "load a model, or swap in a new checkpoint while serving");
    load->add_option("model", model)->required();
    load->add_option("--path", path, "checkpoint; empty: reload the model's file or <repository>/<model>.safetensors");
    auto* unload = app.add_subcommand("unload", "stop serving a model");
    unload->add_option("model", model)->required();
    app.require_subcommand(1);
    LIT_CLI_PARSE(app, argc, argv);

    try {
        lit::ClientOptions options;
        options.dds = dds.get();
        lit::Client client(options);
        if (!client.wait_for_server(std::chrono::milliseconds(wait_ms))) {
            std::fprintf(stderr, "lit-admin: no server on %s domain %d\n", dds.vendor.c_str(), dds.options.domain);
            return 3;
        }
        const lit::msg::ControlOp op = list->parsed() ? lit::msg::LIST : load->parsed() ? lit::msg::LOAD : lit::msg::UNLOAD;
        (void)unload;
        const auto replies = client.control(op, model, path, std::chrono::milliseconds(timeout_ms));
        int failed = 0;
        for (const auto& r : replies) {
            std::printf("%s: %s%s%s\n", r.server_id().c_str(), lit::wire::to_string(r.status()),
                        r.message().empty() ? "" : " - ", r.message().c_str());
            for (const auto& m : r.models())
                std::printf("  %-16s %s  cameras %zu, image %u, state %u, action %u, horizon %u\n", m.name().c_str(),
                            m.version().c_str(), m.cameras().size(), m.image_size(), m.state_dim(), m.action_dim(),
                            m.horizon());
            failed += r.status() != lit::msg::OK;
        }
        if (replies.empty()) std::fprintf(stderr, "lit-admin: no reply within %d ms\n", timeout_ms);
        return replies.empty() || failed ? 2 : 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "lit-admin: %s\n", e.what());
        return 1;
    }
}
