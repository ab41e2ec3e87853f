// config.cpp - configs/server.yaml -> ServerOptions. Unknown keys are refused so typos do not pass silently.
#include "service.h"

#include <yaml-cpp/yaml.h>

#include <set>

namespace lit::server {

namespace {

void refuse_unknown(const YAML::Node& node, const std::string& where, const std::set<std::string>& known) {
    for (const auto& kv : node) {
        const auto key = kv.first.as<std::string>();
        if (!known.count(key)) throw Error(where + ": unknown key '" + key + "'");
    }
}

}  // namespace

ServerOptions load_server_options(const std::string& path) {
    ServerOptions o;
    try {
        const YAML::Node y = YAML::LoadFile(path);
        refuse_unknown(y, path, {"server_id", "dds", "models", "batching", "status_period_ms"});
        o.server_id = y["server_id"].as<std::string>("");
        if (const auto d = y["dds"]) {
            refuse_unknown(d, path + ": dds", {"vendor", "domain", "fastdds_profiles", "cyclone_config", "security_enclave"});
            o.dds.vendor = wire::parse_vendor(d["vendor"].as<std::string>("fastdds"));
            o.dds.domain = d["domain"].as<int>(0);
            o.dds.fastdds_profiles = d["fastdds_profiles"].as<std::string>("");
            o.dds.cyclone_config = d["cyclone_config"].as<std::string>("");
            o.dds.security_enclave = d["security_enclave"].as<std::string>("");
        }
        if (const auto m = y["models"]) {
            refuse_unknown(m, path + ": models",
                           {"repository", "default", "watch", "watch_interval_ms", "storage", "checkpoints"});
            o.repository = m["repository"].as<std::string>("");
            o.default_model = m["default"].as<std::string>("");
            o.watch = m["watch"].as<bool>(false);
            o.watch_interval = std::chrono::milliseconds(m["watch_interval_ms"].as<int>(1000));
            const auto storage = m["storage"].as<std::string>("copy");
            if (storage != "copy" && storage != "map") throw Error(path + ": models.storage must be copy or map");
            o.checkpoint_storage = storage == "map" ? CheckpointStorage::mapped : CheckpointStorage::copied;
            for (const auto& kv : m["checkpoints"]) o.models.emplace_back(kv.first.as<std::string>(), kv.second.as<std::string>());
        }
        if (const auto b = y["batching"]) {
            refuse_unknown(b, path + ": batching", {"max_batch_size", "max_queue_delay_us", "max_queue_size", "instances"});
            o.batching.max_batch_size = b["max_batch_size"].as<int>(o.batching.max_batch_size);
            o.batching.max_queue_delay =
                std::chrono::microseconds(b["max_queue_delay_us"].as<int64_t>(o.batching.max_queue_delay.count()));
            o.batching.max_queue_size = b["max_queue_size"].as<size_t>(o.batching.max_queue_size);
            o.batching.instances = b["instances"].as<int>(o.batching.instances);
        }
        o.status_period = std::chrono::milliseconds(y["status_period_ms"].as<int>(1000));
    } catch (const YAML::Exception& e) {
        throw Error(path + ": " + e.what());
    } catch (const std::invalid_argument& e) {
        throw Error(path + ": " + e.what());
    }
    if (o.batching.max_batch_size < 1) throw Error(path + ": batching.max_batch_size must be at least 1");
    if (o.batching.max_queue_size < 1) throw Error(path + ": batching.max_queue_size must be at least 1");
    return o;
}

}  // namespace lit::server
