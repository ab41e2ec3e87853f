// config.cpp - configs/server.yaml -> ServerOptions. Unknown keys are refused so typos do not pass silently.
#include "service.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <set>

namespace lit::server {

namespace {

void refuse_unknown(const YAML::Node& node, const std::string& where, const std::set<std::string>& known) {
    for (const auto& kv : node) {
        const auto key = kv.first.as<std::string>();
        if (known.count(key)) continue;
        std::string keys;
        for (const auto& k : known) keys += (keys.empty() ? "" : ", ") + k;
        throw Error(where + ": unknown key '" + key + "' (known: " + keys + ")");
    }
}

// the key's value, or fallback when the key is absent. yaml-cpp's as<T>(fallback) also returns the fallback
// when the value does not convert ("domain: seven"), which would start a server on another domain than asked.
template <class T> T value_or(const YAML::Node& node, const char* key, const T& fallback) {
    const YAML::Node v = node[key];
    return v ? v.as<T>() : fallback;
}

// {images: {openpi key: camera, ...}, state: key, instruction: key}; what is not given keeps the default's
openpi::Keys openpi_keys(const YAML::Node& k, const std::string& where, openpi::Keys keys) {
    refuse_unknown(k, where, {"images", "state", "instruction"});
    if (const auto images = k["images"]) {
        keys.images.clear();
        for (const auto& kv : images) keys.images.emplace_back(kv.first.as<std::string>(), kv.second.as<std::string>());
    }
    keys.state = value_or(k, "state", keys.state);
    keys.instruction = value_or(k, "instruction", keys.instruction);
    return keys;
}

// KEY=VALUE with a dotted key (models.default=small): the value, read as YAML, replaces or adds that key
void apply_override(YAML::Node& root, const std::string& kv) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0) throw Error("--set '" + kv + "': expected KEY=VALUE, e.g. models.default=small");
    const std::string key = kv.substr(0, eq);
    std::vector<YAML::Node> path{root};  // yaml-cpp nodes are handles: assigning into a child edits the tree
    size_t from = 0;
    for (size_t dot; (dot = key.find('.', from)) != std::string::npos; from = dot + 1) {
        const std::string part = key.substr(from, dot - from);
        YAML::Node child = path.back()[part];
        if (!child || child.IsNull()) child = YAML::Node(YAML::NodeType::Map);
        if (!child.IsMap()) throw Error("--set '" + kv + "': '" + key.substr(0, dot) + "' is not a section");
        path.back()[part] = child;
        path.push_back(child);
    }
    path.back()[key.substr(from)] = YAML::Load(kv.substr(eq + 1));
}

}  // namespace

ServerOptions load_server_options(const std::string& path, const std::vector<std::string>& overrides) {
    ServerOptions o;
    const std::string where = path.empty() ? "--set" : path;
    std::ifstream file;
    if (!path.empty() && (file.open(path), !file))
        throw Error("cannot read the config file " + path + ": " + std::strerror(errno));
    try {
        YAML::Node root = path.empty() ? YAML::Node(YAML::NodeType::Map) : YAML::Load(file);
        if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);  // an empty file
        for (const auto& kv : overrides) apply_override(root, kv);
        // a mistake in an override is blamed on --set, not on the file: the overrides are read alone first
        if (!path.empty() && !overrides.empty()) load_server_options("", overrides);
        const YAML::Node y = root;  // read through const: a missing key must not be created by looking
        refuse_unknown(y, where, {"server_id", "dds", "models", "batching", "preparing", "limits", "duplicates", "http", "websocket",
                                  "status_period_ms"});
        o.server_id = value_or(y, "server_id", o.server_id);
        if (const auto d = y["dds"]) {
            refuse_unknown(d, where + ": dds", {"vendor", "domain", "fastdds_profiles", "cyclone_config", "security_enclave"});
            o.dds.vendor = wire::parse_vendor(value_or<std::string>(d, "vendor", wire::to_string(o.dds.vendor)));
            o.dds.domain = value_or(d, "domain", o.dds.domain);
            o.dds.fastdds_profiles = value_or(d, "fastdds_profiles", o.dds.fastdds_profiles);
            o.dds.cyclone_config = value_or(d, "cyclone_config", o.dds.cyclone_config);
            o.dds.security_enclave = value_or(d, "security_enclave", o.dds.security_enclave);
        }
        if (const auto m = y["models"]) {
            refuse_unknown(m, where + ": models",
                           {"repository", "default", "watch", "watch_interval_ms", "storage", "checkpoints", "precision",
                            "precisions"});
            o.repository = value_or(m, "repository", o.repository);
            o.default_model = value_or(m, "default", o.default_model);
            o.watch = value_or(m, "watch", o.watch);
            o.watch_interval = std::chrono::milliseconds(value_or<int64_t>(m, "watch_interval_ms", o.watch_interval.count()));
            const auto storage = value_or<std::string>(m, "storage", o.checkpoint_storage == CheckpointStorage::mapped ? "map" : "copy");
            if (storage != "copy" && storage != "map") throw Error(where + ": models.storage must be copy or map");
            o.checkpoint_storage = storage == "map" ? CheckpointStorage::mapped : CheckpointStorage::copied;
            for (const auto& kv : m["checkpoints"]) o.models.emplace_back(kv.first.as<std::string>(), kv.second.as<std::string>());
            // auto: bf16 where this build and CPU run its products (the shipped policy keeps its success in bf16,
            // docs/results.md), else fp32, so the shipped config serves on any CPU
            const auto precision = [&](const std::string& key, const std::string& text) {
                if (text == "auto")
                    return precision_unavailable(Precision::bf16).empty() ? Precision::bf16 : Precision::fp32;
                try {
                    return parse_precision(text);
                } catch (const Error&) {
                    throw Error(where + ": " + key + " must be fp32, bf16 or auto, not '" + text + "'");
                }
            };
            if (m["precision"]) o.precisions.all = precision("models.precision", m["precision"].as<std::string>());
            for (const auto& kv : m["precisions"])
                o.precisions.by_name[kv.first.as<std::string>()] =
                    precision("models.precisions." + kv.first.as<std::string>(), kv.second.as<std::string>());
        }
        if (const auto b = y["batching"]) {
            refuse_unknown(b, where + ": batching", {"max_batch_size", "max_queue_delay_us", "max_queue_size", "instances", "engine_threads"});
            o.batching.max_batch_size = value_or(b, "max_batch_size", o.batching.max_batch_size);
            o.batching.max_queue_delay =
                std::chrono::microseconds(value_or<int64_t>(b, "max_queue_delay_us", o.batching.max_queue_delay.count()));
            o.batching.max_queue_size = value_or(b, "max_queue_size", o.batching.max_queue_size);
            o.batching.instances = value_or(b, "instances", o.batching.instances);
            if (b["engine_threads"])
                o.engine_threads = parse_threads(value_or<std::string>(b, "engine_threads", "auto"),
                                                 where + ": batching.engine_threads");
        }
        if (const auto p = y["preparing"]) {
            refuse_unknown(p, where + ": preparing", {"threads", "max_per_client"});
            o.preparing.threads = value_or(p, "threads", o.preparing.threads);
            o.preparing.max_per_client = value_or(p, "max_per_client", o.preparing.max_per_client);
        }
        if (const auto h = y["http"]) {
            refuse_unknown(h, where + ": http", {"address", "port"});
            o.http_address = value_or(h, "address", o.http_address);
            o.http_port = value_or(h, "port", o.http_port);
            if (o.http_port < 0 || o.http_port > 65535) throw Error(where + ": http.port must be 0 (off) to 65535");
        }
        if (const auto w = y["websocket"]) {
            const std::string ws_where = where + ": websocket";
            refuse_unknown(w, ws_where, {"address", "port", "api_key", "max_frame_bytes", "max_in_flight", "idle_timeout_s",
                                      "io_threads", "keys", "model_keys"});
            auto& ws = o.websocket;
            ws.address = value_or(w, "address", ws.address);
            ws.port = value_or(w, "port", ws.port);
            if (ws.port < 0 || ws.port > 65535) throw Error(ws_where + ".port must be 0 (off) to 65535");
            ws.api_key = value_or(w, "api_key", ws.api_key);
            ws.max_frame_bytes = value_or(w, "max_frame_bytes", ws.max_frame_bytes);
            ws.max_in_flight = value_or(w, "max_in_flight", ws.max_in_flight);
            if (ws.max_in_flight < 1) throw Error(ws_where + ".max_in_flight must be at least 1");
            ws.idle_timeout = std::chrono::seconds(value_or<int64_t>(w, "idle_timeout_s", ws.idle_timeout.count()));
            ws.io_threads = value_or(w, "io_threads", ws.io_threads);
            if (const auto k = w["keys"]) ws.keys = openpi_keys(k, ws_where + ".keys", ws.keys);
            for (const auto& kv : w["model_keys"])
                ws.model_keys[kv.first.as<std::string>()] =
                    openpi_keys(kv.second, ws_where + ".model_keys." + kv.first.as<std::string>(), ws.keys);
        }
        if (const auto l = y["limits"]) {
            refuse_unknown(l, where + ": limits",
                           {"max_name_bytes", "max_instruction_bytes", "max_image_bytes", "max_image_side", "max_images"});
            o.limits.max_name_bytes = value_or(l, "max_name_bytes", o.limits.max_name_bytes);
            o.limits.max_instruction_bytes = value_or(l, "max_instruction_bytes", o.limits.max_instruction_bytes);
            o.limits.max_image_bytes = value_or(l, "max_image_bytes", o.limits.max_image_bytes);
            o.limits.max_image_side = value_or(l, "max_image_side", o.limits.max_image_side);
            o.limits.max_images = value_or(l, "max_images", o.limits.max_images);
        }
        if (const auto d = y["duplicates"]) {
            refuse_unknown(d, where + ": duplicates", {"window_ms", "capacity"});
            o.duplicates.window = std::chrono::milliseconds(value_or<int64_t>(d, "window_ms", o.duplicates.window.count()));
            o.duplicates.capacity = value_or<size_t>(d, "capacity", o.duplicates.capacity);
        }
        o.status_period = std::chrono::milliseconds(value_or<int64_t>(y, "status_period_ms", o.status_period.count()));
    } catch (const YAML::Exception& e) {
        throw Error(where + ": " + e.what());
    } catch (const std::invalid_argument& e) {
        throw Error(where + ": " + e.what());
    }
    if (o.batching.max_batch_size < 1) throw Error(where + ": batching.max_batch_size must be at least 1");
    if (o.batching.max_queue_size < 1) throw Error(where + ": batching.max_queue_size must be at least 1");
    if (o.preparing.threads < 1) throw Error(where + ": preparing.threads must be at least 1");
    if (o.preparing.max_per_client < 1) throw Error(where + ": preparing.max_per_client must be at least 1");
    return o;
}

}  // namespace lit::server
