// config.cpp - parsing, validation and the tensor list of a ModelConfig.
#include "lit/config.h"

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <set>

namespace lit {

using nlohmann::json;

namespace {

template <typename E>
struct EnumNames {
    E value;
    const char* name;
};

constexpr EnumNames<Conditioning> conditioning_names[] = {
    {Conditioning::baseline, "baseline"},
    {Conditioning::stage1, "stage1"},
    {Conditioning::language_state, "language_state"},
    {Conditioning::lit, "lit"},
    {Conditioning::lit_direct_visual, "lit_direct_visual"},
};
constexpr EnumNames<Coupling> coupling_names[] = {{Coupling::cross, "cross"}, {Coupling::joint, "joint"}};
constexpr EnumNames<PoseDecoder> pose_names[] = {
    {PoseDecoder::none, "none"}, {PoseDecoder::latent, "latent"}, {PoseDecoder::backbone, "backbone"}};
constexpr EnumNames<VisualStem> stem_names[] = {{VisualStem::patch, "patch"}, {VisualStem::conv, "conv"}};
constexpr EnumNames<Precision> precision_names[] = {{Precision::fp32, "fp32"}, {Precision::bf16, "bf16"}};

template <typename E, size_t N>
std::string name_of(const EnumNames<E> (&names)[N], E v) {
    for (const auto& n : names)
        if (n.value == v) return n.name;
    return "?";
}

template <typename E, size_t N>
E parse_enum(const EnumNames<E> (&names)[N], const std::string& key, const std::string& s) {
    std::string allowed;
    for (const auto& n : names) {
        if (s == n.name) return n.value;
        allowed += std::string(allowed.empty() ? "" : ", ") + n.name;
    }
    throw Error("config: " + key + " = '" + s + "' is not one of " + allowed);
}

// converts a yaml scalar/sequence/map into json, keeping numbers as numbers.
json yaml_to_json(const YAML::Node& n) {
    switch (n.Type()) {
        case YAML::NodeType::Map: {
            json j = json::object();
            for (const auto& kv : n) j[kv.first.as<std::string>()] = yaml_to_json(kv.second);
            return j;
        }
        case YAML::NodeType::Sequence: {
            json j = json::array();
            for (const auto& v : n) j.push_back(yaml_to_json(v));
            return j;
        }
        case YAML::NodeType::Scalar: {
            const std::string s = n.Scalar();
            if (n.Tag() != "!") {  // unquoted: try number and bool
                try {
                    size_t pos = 0;
                    long long i = std::stoll(s, &pos);
                    if (pos == s.size()) return i;
                    double d = std::stod(s, &pos);
                    if (pos == s.size()) return d;
                } catch (const std::exception&) {
                }
                if (s == "true") return true;
                if (s == "false") return false;
            }
            return s;
        }
        default:
            return nullptr;
    }
}

void require(bool ok, const std::string& what) {
    if (!ok) throw Error("config: " + what);
}

}  // namespace

std::string to_string(Conditioning c) { return name_of(conditioning_names, c); }
std::string to_string(Coupling c) { return name_of(coupling_names, c); }
std::string to_string(PoseDecoder p) { return name_of(pose_names, p); }
std::string to_string(VisualStem v) { return name_of(stem_names, v); }
std::string to_string(Precision p) { return name_of(precision_names, p); }
Precision parse_precision(const std::string& s) { return parse_enum(precision_names, "precision", s); }

int ModelConfig::stem_layers() const {
    int n = 0;
    while ((2 << n) <= patch_size) ++n;
    return n;
}

int ModelConfig::token_in_dim() const {
    return visual_stem == VisualStem::patch ? patch_dim() : stem_channels(stem_layers() - 1);
}

bool ModelConfig::uses_images() const {
    return conditioning != Conditioning::stage1 && conditioning != Conditioning::language_state;
}

bool ModelConfig::uses_interface() const {
    return conditioning == Conditioning::lit || conditioning == Conditioning::lit_direct_visual;
}

void ModelConfig::validate() const {
    require(d_model > 0 && n_layers > 0 && n_heads > 0 && mlp_ratio > 0, "sizes must be positive");
    require(d_model % n_heads == 0, "d_model (" + std::to_string(d_model) + ") must be divisible by n_heads (" +
                                        std::to_string(n_heads) + ")");
    require(d_model % 2 == 0 && d_model >= 4, "d_model must be even and >= 4 (sinusoidal time embedding)");
    require(!cameras.empty(), "at least one camera is needed");
    require(std::set<std::string>(cameras.begin(), cameras.end()).size() == cameras.size(),
            "camera names must be unique");
    require(image_size > 0 && patch_size > 0 && image_size % patch_size == 0,
            "image_size must be a positive multiple of patch_size");
    if (visual_stem == VisualStem::conv) {
        require(patch_size >= 2 && (patch_size & (patch_size - 1)) == 0,
                "visual_stem 'conv' needs a power-of-two patch_size >= 2 (one stride-2 layer per factor of 2)");
        require(stem_width > 0 && stem_width <= 1024, "stem_width must be in 1..1024");
        require(stem_groups >= 0 && (stem_groups == 0 || stem_width % stem_groups == 0),
                "stem_groups (" + std::to_string(stem_groups) + ") must be 0 or divide stem_width (" +
                    std::to_string(stem_width) + ")");
    } else {
        require(stem_groups == 0, "stem_groups needs visual_stem 'conv'");
    }
    require(max_lang_tokens > 0, "max_lang_tokens must be positive");
    require(state_dim > 0 && action_dim > 0 && horizon > 0, "state_dim, action_dim, horizon must be positive");
    require(flow_steps > 0, "flow_steps must be positive");
    require(vocab_size >= 0, "vocab_size must not be negative");
    if (uses_interface()) {
        require(n_latents > 0, "n_latents must be positive");
        require(interface_share > 0, "interface_share must be positive");
    }
    if (conditioning == Conditioning::stage1) require(n_goal_tokens > 0, "n_goal_tokens must be positive");
    require(pose_decoder != PoseDecoder::latent || uses_interface(),
            "pose_decoder 'latent' needs a latent interface (conditioning lit or lit_direct_visual)");
}

json to_json(const ModelConfig& c) {
    json j{{"d_model", c.d_model},
                {"n_layers", c.n_layers},
                {"n_heads", c.n_heads},
                {"mlp_ratio", c.mlp_ratio},
                {"cameras", c.cameras},
                {"image_size", c.image_size},
                {"patch_size", c.patch_size},
                {"max_lang_tokens", c.max_lang_tokens},
                {"state_dim", c.state_dim},
                {"action_dim", c.action_dim},
                {"horizon", c.horizon},
                {"conditioning", to_string(c.conditioning)},
                {"coupling", to_string(c.coupling)},
                {"n_latents", c.n_latents},
                {"interface_share", c.interface_share},
                {"n_goal_tokens", c.n_goal_tokens},
                {"pose_decoder", to_string(c.pose_decoder)},
                {"flow_steps", c.flow_steps},
                {"visual_stem", to_string(c.visual_stem)},
                {"stem_width", c.stem_width}};
    if (c.stem_groups > 0) j["stem_groups"] = c.stem_groups;  // absent: the checkpoints written before it
    return j;
}

ModelConfig config_from_json(const json& j) {
    require(j.is_object(), "expected an object");
    ModelConfig c;
    const json defaults = to_json(c);
    for (const auto& [key, value] : j.items())
        require(defaults.contains(key) || key == "stem_groups", "unknown key '" + key + "'");
    auto get_int = [&](const char* key, int& out) {
        if (!j.contains(key)) return;
        require(j[key].is_number_integer(), std::string(key) + " must be an integer");
        out = j[key].get<int>();
    };
    auto get_str = [&](const char* key) -> std::string {
        require(j[key].is_string(), std::string(key) + " must be a string");
        return j[key].get<std::string>();
    };
    get_int("d_model", c.d_model);
    get_int("n_layers", c.n_layers);
    get_int("n_heads", c.n_heads);
    get_int("mlp_ratio", c.mlp_ratio);
    get_int("image_size", c.image_size);
    get_int("patch_size", c.patch_size);
    get_int("max_lang_tokens", c.max_lang_tokens);
    get_int("state_dim", c.state_dim);
    get_int("action_dim", c.action_dim);
    get_int("horizon", c.horizon);
    get_int("n_latents", c.n_latents);
    get_int("interface_share", c.interface_share);
    get_int("n_goal_tokens", c.n_goal_tokens);
    get_int("flow_steps", c.flow_steps);
    get_int("stem_width", c.stem_width);
    get_int("stem_groups", c.stem_groups);
    if (j.contains("cameras")) {
        require(j["cameras"].is_array(), "cameras must be a list of names");
        c.cameras.clear();
        for (const auto& cam : j["cameras"]) {
            require(cam.is_string(), "cameras must be a list of names");
            c.cameras.push_back(cam.get<std::string>());
        }
    }
    if (j.contains("conditioning"))
        c.conditioning = parse_enum(conditioning_names, "conditioning", get_str("conditioning"));
    if (j.contains("coupling")) c.coupling = parse_enum(coupling_names, "coupling", get_str("coupling"));
    if (j.contains("pose_decoder"))
        c.pose_decoder = parse_enum(pose_names, "pose_decoder", get_str("pose_decoder"));
    if (j.contains("visual_stem")) c.visual_stem = parse_enum(stem_names, "visual_stem", get_str("visual_stem"));
    return c;
}

ModelConfig config_from_yaml_file(const std::string& path) {
    YAML::Node root;
    try {
        root = YAML::LoadFile(path);
    } catch (const YAML::Exception& e) {
        throw Error("config " + path + ": " + e.what());
    }
    try {
        return config_from_json(yaml_to_json(root));
    } catch (const Error& e) {
        throw Error(path + ": " + e.what());
    }
}

std::vector<TensorSpec> expected_tensors(const ModelConfig& c) {
    const int64_t d = c.d_model, S = c.state_dim, A = c.action_dim, M = int64_t(c.mlp_ratio) * d;
    std::vector<TensorSpec> t;
    auto linear = [&](const std::string& name, int64_t out, int64_t in) {
        t.push_back({name + ".weight", {out, in}});
        t.push_back({name + ".bias", {out}});
    };
    auto norm = [&](const std::string& name) {
        t.push_back({name + ".weight", {d}});
        t.push_back({name + ".bias", {d}});
    };
    auto mlp = [&](const std::string& name) {
        linear(name + ".fc1", M, d);
        linear(name + ".fc2", d, M);
    };

    t.push_back({"backbone.tok_embed", {c.vocab_size, d}});
    t.push_back({"backbone.lang_pos_embed", {c.max_lang_tokens, d}});
    linear("backbone.state_proj", d, S);
    if (c.visual_stem == VisualStem::conv)
        for (int i = 0, in = 3; i < c.stem_layers(); in = c.stem_channels(i++))
            t.push_back({"backbone.stem." + std::to_string(i) + ".weight", {c.stem_channels(i), in, 3, 3}}),
                t.push_back({"backbone.stem." + std::to_string(i) + ".bias", {c.stem_channels(i)}});
    if (c.visual_stem == VisualStem::conv && c.stem_groups > 0)
        for (int i = 0; i < c.stem_layers(); ++i)
            for (const char* part : {".weight", ".bias"})
                t.push_back({"backbone.stem_norm." + std::to_string(i) + part, {c.stem_channels(i)}});
    linear("backbone.patch_embed", d, c.token_in_dim());
    t.push_back({"backbone.pos_embed", {c.patches_per_camera(), d}});
    t.push_back({"backbone.cam_embed", {int64_t(c.cameras.size()), d}});
    for (int i = 0; i < c.n_layers; ++i) {
        const std::string p = "backbone.layers." + std::to_string(i);
        norm(p + ".ln1");
        linear(p + ".attn.qkv", 3 * d, d);
        linear(p + ".attn.out", d, d);
        norm(p + ".ln2");
        mlp(p + ".mlp");
    }

    if (c.uses_interface()) {
        t.push_back({"interface.latents", {c.n_latents, d}});
        for (int j = 0; j < c.interface_blocks(); ++j) {
            const std::string p = "interface.blocks." + std::to_string(j);
            norm(p + ".ln_sa");
            linear(p + ".sa.qkv", 3 * d, d);
            linear(p + ".sa.out", d, d);
            for (const char* ca : {"sem", "vis"}) {
                norm(p + ".ln_" + ca + "_q");
                norm(p + ".ln_" + ca + "_kv");
                linear(p + ".ca_" + ca + ".q", d, d);
                linear(p + ".ca_" + ca + ".kv", 2 * d, d);
                linear(p + ".ca_" + ca + ".out", d, d);
            }
        }
    }
    if (c.conditioning == Conditioning::stage1) {
        linear("goal_encoder.fc1", d, S);
        linear("goal_encoder.fc2", d, d);
        linear("goal_encoder.fc3", c.n_goal_tokens * d, d);
    }
    if (c.pose_decoder != PoseDecoder::none) {
        norm("pose_decoder.ln");
        linear("pose_decoder.fc1", d, d);
        linear("pose_decoder.fc2", S, d);
    }

    linear("expert.action_in", d, A);
    t.push_back({"expert.action_pos", {c.horizon, d}});
    linear("expert.time_mlp.fc1", d, d);
    linear("expert.time_mlp.fc2", d, d);
    const bool cross = c.coupling == Coupling::cross;
    for (int i = 0; i < c.n_layers; ++i) {
        const std::string p = "expert.layers." + std::to_string(i);
        linear(p + ".ada", (cross ? 9 : 6) * d, d);
        norm(p + ".ln_cond");
        if (cross) {
            linear(p + ".sa.qkv", 3 * d, d);
            linear(p + ".sa.out", d, d);
            linear(p + ".ca.q", d, d);
            linear(p + ".ca.kv", 2 * d, d);
            linear(p + ".ca.out", d, d);
        } else {
            linear(p + ".attn.qkv", 3 * d, d);
            linear(p + ".attn.cond_kv", 2 * d, d);
            linear(p + ".attn.out", d, d);
        }
        mlp(p + ".mlp");
    }
    linear("expert.final_ada", 2 * d, d);
    linear("expert.action_out", A, d);
    return t;
}

void Normalization::validate(const ModelConfig& c) const {
    auto check = [](const std::vector<float>& v, size_t n, const char* name, bool positive) {
        if (v.size() != n)
            throw Error(std::string("normalization: ") + name + " has " + std::to_string(v.size()) +
                        " values, expected " + std::to_string(n));
        for (float x : v) {
            if (!std::isfinite(x)) throw Error(std::string("normalization: ") + name + " is not finite");
            if (positive && !(x > 0)) throw Error(std::string("normalization: ") + name + " must be > 0");
        }
    };
    check(state_mean, c.state_dim, "state_mean", false);
    check(state_std, c.state_dim, "state_std", true);
    check(action_mean, c.action_dim, "action_mean", false);
    check(action_std, c.action_dim, "action_std", true);
}

json to_json(const Normalization& n) {
    return json{{"state_mean", n.state_mean},
                {"state_std", n.state_std},
                {"action_mean", n.action_mean},
                {"action_std", n.action_std}};
}

Normalization normalization_from_json(const json& j) {
    Normalization n;
    try {
        n.state_mean = j.at("state_mean").get<std::vector<float>>();
        n.state_std = j.at("state_std").get<std::vector<float>>();
        n.action_mean = j.at("action_mean").get<std::vector<float>>();
        n.action_std = j.at("action_std").get<std::vector<float>>();
    } catch (const json::exception& e) {
        throw Error(std::string("normalization: ") + e.what());
    }
    return n;
}

}  // namespace lit
