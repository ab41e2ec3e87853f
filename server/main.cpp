// lit-server: host LIT policies over DDS with dynamic batching.
//   lit-server --config configs/server.yaml [--vendor cyclone] [--model small=ckpt.safetensors] ...
// Command-line flags override the YAML. SIGTERM or SIGINT: finish queued work, then exit.
#include "service.h"

#include "lit/cli.h"
#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdlib>

int main(int argc, char** argv) {
    CLI::App app{"lit-server: serve LIT and TorchScript policies over DDS and openpi's WebSocket protocol"};
    std::string http_address, engine_threads, config, vendor, fastdds_profiles, cyclone_config, security_enclave, repository, server_id, log_level = "info";
    std::vector<std::string> models, sets;
    std::string websocket_address;
    int domain = -1, max_batch = 0, max_queue = 0, instances = 0, http_port = -1, websocket_port = -1;
    int64_t max_delay_us = -1, duplicate_window_ms = -1;
    bool watch = false;
    app.add_option("--config", config, "server YAML (configs/server.yaml)");
    app.add_option("--set", sets,
                   "KEY=VALUE: any server.yaml key by its dotted path, e.g. models.default=small or "
                   "duplicates.window_ms=0 (repeatable; applied to the YAML, before the flags below)");
    app.add_option("--vendor", vendor, "fastdds or cyclone");
    app.add_option("--domain", domain, "DDS domain id");
    app.add_option("--fastdds-profiles", fastdds_profiles, "Fast DDS XML profiles");
    app.add_option("--cyclone-config", cyclone_config, "Cyclone DDS config file");
    app.add_option("--security-enclave", security_enclave, "DDS Security: keystore/enclaves/<identity> (secure mode)");
    app.add_option("--repository", repository, "folder of <name>.safetensors (LIT) and <name>.pt (TorchScript) files");
    app.add_option("--model", models, "name=file: a LIT checkpoint (.safetensors) or a TorchScript archive, repeatable");
    app.add_option("--server-id", server_id, "replica name");
    app.add_option("--max-batch-size", max_batch);
    app.add_option("--max-queue-delay-us", max_delay_us);
    app.add_option("--max-queue-size", max_queue);
    app.add_option("--instances", instances, "batch worker threads");
    app.add_option("--duplicate-window-ms", duplicate_window_ms,
                   "a resent request id is answered from its first reply for this long; 0: off");
    app.add_option("--threads", engine_threads,
                   "engine threads per batch (OpenMP, and LibTorch's at::set_num_threads for TorchScript models): auto (the cores other processes leave free, re-measured every second) "
                   "or a count; OMP_NUM_THREADS also fixes it");
    app.add_option("--http-address", http_address, "address of the HTTP endpoints (health, metrics)");
    app.add_option("--http-port", http_port, "port of the HTTP endpoints; 0 turns them off")->check(CLI::Range(0, 65535));
    app.add_option("--websocket-address", websocket_address, "address of the openpi WebSocket front end");
    app.add_option("--websocket-port", websocket_port,
                   "port of the openpi WebSocket front end (openpi's is 8000); 0 turns it off. The API key, if any, "
                   "comes from websocket.api_key or $LIT_API_KEY")
        ->check(CLI::Range(0, 65535));
    app.add_flag("--watch", watch, "reload repository checkpoints that change");
    app.add_option("--log-level", log_level, "trace, debug, info, warn, error");
    LIT_CLI_PARSE(app, argc, argv);
    spdlog::set_level(spdlog::level::from_str(log_level));

    // block the stop signals before any thread starts, so only sigwait below receives them
    sigset_t stop;
    sigemptyset(&stop);
    sigaddset(&stop, SIGTERM);
    sigaddset(&stop, SIGINT);
    pthread_sigmask(SIG_BLOCK, &stop, nullptr);

    try {
        lit::server::ServerOptions o = config.empty() && sets.empty() ? lit::server::ServerOptions{}
                                                                       : lit::server::load_server_options(config, sets);
        if (!vendor.empty()) o.dds.vendor = lit::wire::parse_vendor(vendor);
        if (domain >= 0) o.dds.domain = domain;
        if (!fastdds_profiles.empty()) o.dds.fastdds_profiles = fastdds_profiles;
        if (!cyclone_config.empty()) o.dds.cyclone_config = cyclone_config;
        if (!security_enclave.empty()) o.dds.security_enclave = security_enclave;
        if (!repository.empty()) o.repository = repository;
        if (!server_id.empty()) o.server_id = server_id;
        for (const auto& m : models) {
            const auto eq = m.find('=');
            if (eq == std::string::npos) throw lit::Error("--model expects name=path, got '" + m + "'");
            o.models.emplace_back(m.substr(0, eq), m.substr(eq + 1));
        }
        if (max_batch > 0) o.batching.max_batch_size = max_batch;
        if (max_delay_us >= 0) o.batching.max_queue_delay = std::chrono::microseconds(max_delay_us);
        if (max_queue > 0) o.batching.max_queue_size = size_t(max_queue);
        if (instances > 0) o.batching.instances = instances;
        if (duplicate_window_ms >= 0) o.duplicates.window = std::chrono::milliseconds(duplicate_window_ms);
        if (!http_address.empty()) o.http_address = http_address;
        if (http_port >= 0) o.http_port = http_port;
        if (!websocket_address.empty()) o.websocket.address = websocket_address;
        if (websocket_port >= 0) o.websocket.port = websocket_port;
        if (const char* key = std::getenv("LIT_API_KEY"); key && *key) o.websocket.api_key = key;
        if (!engine_threads.empty()) o.engine_threads = lit::parse_threads(engine_threads, "--threads");
        o.watch |= watch;

        lit::server::Server server(std::move(o));
        int sig = 0;
        sigwait(&stop, &sig);
        spdlog::info("signal {}", sig);
        server.shutdown();
    } catch (const std::exception& e) {
        spdlog::critical("{}", e.what());
        return 1;
    }
    return 0;
}
