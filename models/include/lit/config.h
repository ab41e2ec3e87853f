// lit/config.h - the LIT policy configuration and the tensor list it implies (docs/model.md).
#pragma once

#include "lit/error.h"

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace lit {

// what conditions expert layer l (docs/model.md, "Conditioning C_l of each variant").
enum class Conditioning { baseline, stage1, language_state, lit, lit_direct_visual };
// how the expert reads C_l: cross-attention (MolmoAct2) or joint attention over [C_l; actions] (pi0.5).
enum class Coupling { cross, joint };
// where the pose decoder reads from, if there is one.
enum class PoseDecoder { none, latent, backbone };
// how camera images become visual tokens: one linear map per patch (ViT), or a small convolutional stem
// whose feature map has one cell per patch (ViT-hybrid): log2(patch_size) 3x3 stride-2 convolutions with GELU.
enum class VisualStem { patch, conv };
// how the engine runs a model's matrix products (not a property of the checkpoint): fp32, or bf16 operands with
// fp32 accumulation through oneDNN (models/src/bf16.h)
enum class Precision { fp32, bf16 };

struct ModelConfig {
    int d_model = 128;
    int n_layers = 4;
    int n_heads = 4;
    int mlp_ratio = 4;
    std::vector<std::string> cameras = {"agentview", "wrist"};
    int image_size = 64;
    int patch_size = 8;
    int max_lang_tokens = 32;
    int state_dim = 8;
    int action_dim = 7;
    int horizon = 8;
    Conditioning conditioning = Conditioning::lit;
    Coupling coupling = Coupling::cross;
    int n_latents = 100;
    int interface_share = 2;
    int n_goal_tokens = 4;
    PoseDecoder pose_decoder = PoseDecoder::latent;
    int flow_steps = 10;
    VisualStem visual_stem = VisualStem::patch;
    int stem_width = 16;  // conv stem: layer i has stem_width * 2^i channels
    // conv stem: GroupNorm with this many groups between each convolution and its GELU, 0 for none. Without it
    // the stem learnt colour ~50x slower (docs/pretraining.md, "Why pretraining learnt nothing")
    int stem_groups = 0;
    int vocab_size = 0;  // set from the checkpoint's vocabulary, not from the config json

    int head_dim() const { return d_model / n_heads; }
    int patches_per_camera() const { return (image_size / patch_size) * (image_size / patch_size); }
    int patch_dim() const { return 3 * patch_size * patch_size; }
    // conv stem: number of stride-2 layers and the channels of layer i (0-based)
    int stem_layers() const;
    int stem_channels(int layer) const { return stem_width << layer; }
    // width of one visual token before patch_embed: patch_dim for the patch stem, the last channels for conv
    int token_in_dim() const;
    int visual_tokens() const { return static_cast<int>(cameras.size()) * patches_per_camera(); }
    int interface_blocks() const { return (n_layers + interface_share - 1) / interface_share; }
    // whether the backbone reads images at all (stage-1 style conditionings are image-free).
    bool uses_images() const;
    // whether a latent interface exists.
    bool uses_interface() const;

    // throws Error naming the first inconsistent field.
    void validate() const;
};

nlohmann::json to_json(const ModelConfig& c);
ModelConfig config_from_json(const nlohmann::json& j);  // missing keys take defaults; unknown keys are refused
ModelConfig config_from_yaml_file(const std::string& path);

std::string to_string(Conditioning c);
std::string to_string(Coupling c);
std::string to_string(PoseDecoder p);
std::string to_string(VisualStem s);
std::string to_string(Precision p);
Precision parse_precision(const std::string& s);  // "fp32" | "bf16"; throws Error naming the choices

// one tensor the checkpoint of a config must hold.
struct TensorSpec {
    std::string name;
    std::vector<int64_t> shape;
};
// the single source of truth for tensor names and shapes, shared by loader, random init and trainer.
std::vector<TensorSpec> expected_tensors(const ModelConfig& c);

// z-score statistics of state and action (docs/model.md, "Inputs and preprocessing").
struct Normalization {
    std::vector<float> state_mean, state_std, action_mean, action_std;
    void validate(const ModelConfig& c) const;
};
nlohmann::json to_json(const Normalization& n);
Normalization normalization_from_json(const nlohmann::json& j);

}  // namespace lit
