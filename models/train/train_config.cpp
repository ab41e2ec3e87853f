// train_config.cpp - parsing and checking of training yamls.
#include "train_config.h"

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <set>

namespace lit::train {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

void require(bool ok, const std::string& what) {
    if (!ok) throw Error("train config: " + what);
}

// a model-yaml value as json: integers stay integers, lists become lists of strings (cameras).
json scalar_json(const YAML::Node& n) {
    if (n.IsSequence()) {
        json j = json::array();
        for (const auto& v : n) j.push_back(v.as<std::string>());
        return j;
    }
    try {
        return n.as<int>();
    } catch (const YAML::Exception&) {
        return n.as<std::string>();
    }
}

void merge_model_keys(const YAML::Node& map, json& into) {
    require(map.IsMap(), "model must be a map of model keys");
    for (const auto& kv : map) into[kv.first.as<std::string>()] = scalar_json(kv.second);
}

// a path written in a config: as given, next to the config, or from the repository root (configs/train/..);
// the path as written when none of those exists.
std::string resolve_if_present(const std::string& p, const fs::path& config_dir) {
    for (const fs::path& c : {fs::path(p), config_dir / p, config_dir / ".." / ".." / p})
        if (fs::exists(c)) return c.string();
    return p;
}

std::string resolve(const std::string& p, const fs::path& config_dir) {
    const std::string found = resolve_if_present(p, config_dir);
    if (!fs::exists(found)) throw Error("train config: file '" + p + "' not found");
    return found;
}

template <typename E>
E parse_enum(const std::string& key, const std::string& value) {
    // the engine parses enums inside config_from_json; reuse it through a one-key object
    ModelConfig c = config_from_json(json{{key, value}});
    if constexpr (std::is_same_v<E, Conditioning>) return c.conditioning;
    else return c.pose_decoder;
}

}  // namespace

ModelConfig TrainConfig::stage_model(const StageSpec& s) const {
    ModelConfig c = model;
    c.conditioning = s.conditioning;
    c.pose_decoder = s.pose_decoder;
    return c;
}

std::vector<int64_t> TrainConfig::stage_steps() const {
    std::vector<int64_t> out;
    int64_t used = 0;
    for (size_t i = 0; i < stages.size(); ++i) {
        const int64_t n = i + 1 == stages.size() ? steps - used : int64_t(std::llround(double(steps) * stages[i].fraction));
        out.push_back(n);
        used += n;
    }
    return out;
}

void TrainConfig::validate() const {
    require(!variant.empty(), "variant is missing");
    require(!stages.empty(), "at least one stage is needed");
    require(steps >= int64_t(stages.size()), "steps must give every stage at least one step");
    require(batch_size > 0 && flow_samples_per_obs > 0, "batch_size and flow_samples_per_obs must be positive");
    require(lr > 0 && weight_decay >= 0 && grad_clip > 0 && pose_weight >= 0, "lr, grad_clip must be positive");
    require(warmup_steps >= 0 && min_lr_ratio >= 0 && min_lr_ratio <= 1, "warmup_steps, min_lr_ratio out of range");
    require(log_every > 0 && checkpoint_every > 0, "log_every and checkpoint_every must be positive");
    require(data.shift_pixels >= 0 && data.shift_pixels < model.image_size, "data.shift_pixels must be in 0..image_size-1");
    require(data.color_jitter >= 0 && data.color_jitter < 1, "data.color_jitter must be in [0, 1)");
    std::set<std::string> names;
    for (const auto& s : stages) {
        require(names.insert(s.name).second, "stage name '" + s.name + "' appears twice");
        ModelConfig c = stage_model(s);
        c.vocab_size = 1;
        c.validate();
        require(!s.freeze_backbone || !c.uses_images(),
                "stage '" + s.name + "' freezes the backbone but its conditioning reads images");
    }
    for (auto n : stage_steps()) require(n > 0, "a stage would get no steps (check stage1_fraction)");
    for (size_t k = 0; k < stages.size(); ++k)
        require(stages[k].freeze_expert_steps >= 0 && stages[k].freeze_expert_steps < stage_steps()[k],
                "stage " + stages[k].name + ": freeze_expert_steps must be at least 0 and fewer than its " +
                    std::to_string(stage_steps()[k]) + " steps");
    require(init.empty() || backbone_init.empty(), "init and backbone_init exclude each other (init loads the backbone too)");
}

namespace {

// a config may name another as its base ("base: ../train/default.yaml"), or several ("base: [../lit.yaml,
// premise.yaml]", merged left to right: one axis per file, e.g. a variant's stages and an experiment's model): it
// has the bases' keys, each replaced whole by the one written later (a stages list or a data map is replaced, not
// merged), so a variant of a recipe states only what differs. A base's file paths are resolved next to that base.
YAML::Node load_with_base(const std::string& path, int depth = 0) {
    YAML::Node root;
    try {
        root = YAML::LoadFile(path);
    } catch (const YAML::Exception& e) {
        throw Error("train config " + path + ": " + e.what());
    }
    if (!root.IsMap() || !root["base"]) return root;
    if (depth >= 8) throw Error("train config " + path + ": bases nest more than 8 deep (a cycle?)");
    const fs::path dir = fs::path(path).parent_path();
    std::vector<std::string> bases;
    if (root["base"].IsSequence())
        for (const auto& b : root["base"]) bases.push_back(b.as<std::string>());
    else
        bases.push_back(root["base"].as<std::string>());
    if (bases.empty()) throw Error("train config " + path + ": base is an empty list");
    YAML::Node merged(YAML::NodeType::Map);
    for (const std::string& b : bases) {
        const std::string base_path = resolve(b, dir);
        YAML::Node node = load_with_base(base_path, depth + 1);
        const YAML::Node& read = node;  // a const lookup adds no key
        for (const char* key : {"model_config", "backbone_init", "init"})
            if (read[key]) node[key] = resolve_if_present(read[key].as<std::string>(), fs::path(base_path).parent_path());
        for (const auto& kv : node) merged[kv.first.as<std::string>()] = kv.second;
    }
    for (const auto& kv : root)
        if (kv.first.as<std::string>() != "base") merged[kv.first.as<std::string>()] = kv.second;
    return merged;
}

}  // namespace

TrainConfig train_config_from_yaml_file(const std::string& path) {
    const YAML::Node root = load_with_base(path);
    const fs::path dir = fs::path(path).parent_path();
    const std::set<std::string> known = {"variant", "model_config", "model", "stages", "stage1_fraction", "data",
                                         "steps", "batch_size", "flow_samples_per_obs", "lr", "weight_decay",
                                         "beta1", "beta2", "warmup_steps", "min_lr_ratio", "grad_clip",
                                         "pose_weight", "seed", "log_every", "checkpoint_every", "backbone_init", "init",
                                         "precision"};
    TrainConfig t;
    try {
        require(root.IsMap(), "expected a map");
        for (const auto& kv : root) require(known.count(kv.first.as<std::string>()), "unknown key '" + kv.first.as<std::string>() + "'");
        t.variant = root["variant"] ? root["variant"].as<std::string>() : "";

        json model = json::object();
        if (root["model_config"]) {
            const YAML::Node m = YAML::LoadFile(resolve(root["model_config"].as<std::string>(), dir));
            merge_model_keys(m, model);
        }
        if (root["model"]) merge_model_keys(root["model"], model);
        t.model = config_from_json(model);

        auto get = [&](const char* key, auto& out) {
            if (root[key]) out = root[key].as<std::decay_t<decltype(out)>>();
        };
        get("steps", t.steps), get("batch_size", t.batch_size), get("flow_samples_per_obs", t.flow_samples_per_obs);
        get("lr", t.lr), get("weight_decay", t.weight_decay), get("beta1", t.beta1), get("beta2", t.beta2);
        get("warmup_steps", t.warmup_steps), get("min_lr_ratio", t.min_lr_ratio), get("grad_clip", t.grad_clip);
        get("pose_weight", t.pose_weight), get("seed", t.seed), get("log_every", t.log_every);
        get("checkpoint_every", t.checkpoint_every);
        if (root["precision"]) t.precision = parse_precision(root["precision"].as<std::string>());
        if (root["backbone_init"]) t.backbone_init = resolve(root["backbone_init"].as<std::string>(), dir);
        // init names a run's output, which may not exist yet when the config is read: Checkpoint::open names it then
        if (root["init"]) t.init = resolve_if_present(root["init"].as<std::string>(), dir);

        require(root["stages"] && root["stages"].IsSequence(), "stages must be a list");
        const std::set<std::string> stage_keys = {"name", "conditioning", "pose_decoder", "freeze_backbone", "freeze_expert_steps"};
        for (const auto& s : root["stages"]) {
            require(s.IsMap(), "each stage must be a map");
            for (const auto& kv : s)
                require(stage_keys.count(kv.first.as<std::string>()), "unknown stage key '" + kv.first.as<std::string>() + "'");
            StageSpec spec;
            require(bool(s["conditioning"]), "a stage needs a conditioning");
            spec.conditioning = parse_enum<Conditioning>("conditioning", s["conditioning"].as<std::string>());
            if (s["pose_decoder"]) spec.pose_decoder = parse_enum<PoseDecoder>("pose_decoder", s["pose_decoder"].as<std::string>());
            ModelConfig c = t.stage_model(spec);
            spec.freeze_backbone = s["freeze_backbone"] ? s["freeze_backbone"].as<bool>() : !c.uses_images();
            if (s["freeze_expert_steps"]) spec.freeze_expert_steps = s["freeze_expert_steps"].as<int64_t>();
            spec.name = s["name"] ? s["name"].as<std::string>() : "stage" + std::to_string(t.stages.size() + 1);
            t.stages.push_back(spec);
        }
        // default split 1/3 stage 1, 2/3 stage 2; single-stage variants take every step
        const double first = root["stage1_fraction"] ? root["stage1_fraction"].as<double>() : 1.0 / 3.0;
        require(t.stages.size() <= 2, "at most two stages are supported");
        if (t.stages.size() == 2) t.stages[0].fraction = first, t.stages[1].fraction = 1.0 - first;

        if (const YAML::Node d = root["data"]) {
            require(d.IsMap(), "data must be a map");
            for (const auto& kv : d) {
                const std::string k = kv.first.as<std::string>();
                if (k == "flip_images") t.data.flip_images = kv.second.as<bool>();
                else if (k == "state_keys") t.data.state_keys = kv.second.as<std::vector<std::string>>();
                else if (k == "shift_pixels") t.data.shift_pixels = kv.second.as<int>();
                else if (k == "color_jitter") t.data.color_jitter = kv.second.as<double>();
                else if (k == "action_key") t.data.action_key = kv.second.as<std::string>();
                else if (k == "camera_keys") t.data.camera_keys = kv.second.as<std::map<std::string, std::string>>();
                else require(false, "unknown data key '" + k + "'");
            }
        }
        t.validate();
    } catch (const YAML::Exception& e) {
        throw Error("train config " + path + ": " + e.what());
    } catch (const Error& e) {
        throw Error(path + ": " + e.what());
    }
    return t;
}

}  // namespace lit::train
