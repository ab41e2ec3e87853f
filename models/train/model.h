// model.h - the LIT policy in LibTorch, module for module and tensor name for tensor name as docs/model.md
// and the Eigen engine (models/src/forward.cpp). Batches are padded: language rows carry a key mask.
#pragma once

#include "attention.h"
#include "batch.h"

#include "lit/checkpoint.h"
#include "lit/config.h"

#include <torch/torch.h>

#include <map>
#include <string>
#include <vector>

namespace lit::train {

enum class Activation { gelu, silu };

struct MlpImpl : torch::nn::Module {
    MlpImpl(int in, int hidden, int out, Activation act = Activation::gelu);
    torch::Tensor forward(const torch::Tensor& x);  // fc2(act(fc1(x)))
    torch::nn::Linear fc1{nullptr}, fc2{nullptr};
    Activation act;
};
TORCH_MODULE(Mlp);

// self-attention: qkv rows [q; k; v], then out.
struct SelfAttentionImpl : torch::nn::Module {
    explicit SelfAttentionImpl(int d);
    torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& key_bias, int n_heads);
    torch::nn::Linear qkv{nullptr}, out{nullptr};
};
TORCH_MODULE(SelfAttention);

// cross-attention: q from the queries, kv rows [k; v] from the source.
struct CrossAttentionImpl : torch::nn::Module {
    explicit CrossAttentionImpl(int d);
    torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& kv, const torch::Tensor& key_bias, int n_heads);
    torch::nn::Linear q{nullptr}, kv{nullptr}, out{nullptr};
};
TORCH_MODULE(CrossAttention);

// joint attention of pi0.5: actions attend to [C_l; actions]; the condition rows have their own keys/values.
struct JointAttentionImpl : torch::nn::Module {
    explicit JointAttentionImpl(int d);
    torch::nn::Linear qkv{nullptr}, cond_kv{nullptr}, out{nullptr};
};
TORCH_MODULE(JointAttention);

struct BackboneLayerImpl : torch::nn::Module {
    explicit BackboneLayerImpl(const ModelConfig& c);
    torch::nn::LayerNorm ln1{nullptr}, ln2{nullptr};
    SelfAttention attn{nullptr};
    Mlp mlp{nullptr};
};
TORCH_MODULE(BackboneLayer);

// what the backbone hands on: H_l split into language+state rows and visual rows, per layer.
struct Encoded {
    std::vector<torch::Tensor> sem, vis;  // (B, T+1, d), (B, V, d) per layer (vis empty when image-free)
    torch::Tensor sem_bias;               // (B, 1, 1, T+1): -inf at padded language rows
    torch::Tensor sem_mask;               // (B, T+1) float, 1 for real rows
};

struct BackboneImpl : torch::nn::Module {
    explicit BackboneImpl(const ModelConfig& c);
    Encoded forward(const Batch& b, bool use_images);
    ModelConfig c;
    torch::Tensor tok_embed, lang_pos_embed, pos_embed, cam_embed;
    torch::nn::Linear state_proj{nullptr}, patch_embed{nullptr};
    torch::nn::ModuleList stem;  // conv stem: 3x3 stride-2 convolutions (empty for the patch stem)
    torch::nn::ModuleList stem_norm;  // conv stem with stem_groups: a GroupNorm after each convolution
    torch::nn::ModuleList layers;
    // what patch_embed reads: the patch rows (B, V, patch_dim), or the conv stem's last map (B, V, channels)
    torch::Tensor visual_features(const torch::Tensor& patches);
};
TORCH_MODULE(Backbone);

struct InterfaceBlockImpl : torch::nn::Module {
    explicit InterfaceBlockImpl(int d);
    torch::nn::LayerNorm ln_sa{nullptr}, ln_sem_q{nullptr}, ln_sem_kv{nullptr}, ln_vis_q{nullptr}, ln_vis_kv{nullptr};
    SelfAttention sa{nullptr};
    CrossAttention ca_sem{nullptr}, ca_vis{nullptr};
};
TORCH_MODULE(InterfaceBlock);

// K latent tokens reading every backbone layer; returns Z_l, l = 1..L.
struct InterfaceImpl : torch::nn::Module {
    explicit InterfaceImpl(const ModelConfig& c);
    std::vector<torch::Tensor> forward(const Encoded& e);
    ModelConfig c;
    torch::Tensor latents;
    torch::nn::ModuleList blocks;
};
TORCH_MODULE(Interface);

struct GoalEncoderImpl : torch::nn::Module {
    explicit GoalEncoderImpl(const ModelConfig& c);
    torch::Tensor forward(const torch::Tensor& goal);  // (B, S) -> (B, n_goal_tokens, d)
    int n_tokens;
    torch::nn::Linear fc1{nullptr}, fc2{nullptr}, fc3{nullptr};
};
TORCH_MODULE(GoalEncoder);

struct PoseHeadImpl : torch::nn::Module {
    explicit PoseHeadImpl(const ModelConfig& c);
    torch::Tensor forward(const torch::Tensor& f, const torch::Tensor& row_mask);  // (B, n, d) -> (B, S)
    torch::nn::LayerNorm ln{nullptr};
    torch::nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(PoseHead);

struct ExpertLayerImpl : torch::nn::Module {
    explicit ExpertLayerImpl(const ModelConfig& c);
    torch::nn::Linear ada{nullptr};
    torch::nn::LayerNorm ln_cond{nullptr};
    SelfAttention sa{nullptr};  // cross coupling
    CrossAttention ca{nullptr};
    JointAttention attn{nullptr};  // joint coupling
    Mlp mlp{nullptr};
    // the projection of LN_cond(C_l) to this layer's keys and values
    torch::Tensor cond_kv(const torch::Tensor& c);
};
TORCH_MODULE(ExpertLayer);

// the condition of every expert layer, computed once per observation: keys/values of LN_cond(C_l).
struct Condition {
    std::vector<torch::Tensor> kv;  // (B, C, 2d) per layer
    torch::Tensor bias;             // (B, 1, 1, C), -inf at padded rows; undefined when no row can be padded
};

struct ExpertImpl : torch::nn::Module {
    explicit ExpertImpl(const ModelConfig& c);
    // velocity of F noisy chunks per observation: a_tau (B, F, H, A), tau (B, F) -> (B, F, H, A)
    torch::Tensor forward(const torch::Tensor& a_tau, const torch::Tensor& tau, const Condition& cond);
    ModelConfig c;
    torch::nn::Linear action_in{nullptr}, final_ada{nullptr}, action_out{nullptr};
    torch::Tensor action_pos;
    Mlp time_mlp{nullptr};
    torch::nn::ModuleList layers;
};
TORCH_MODULE(Expert);

// losses of one step (scalars); pose is undefined without a pose decoder.
struct Losses {
    torch::Tensor action, pose, total;
};

struct TorchPolicyImpl : torch::nn::Module {
    explicit TorchPolicyImpl(const ModelConfig& c);

    // backbone (without gradients when frozen), interface, goal tokens, conditioning and its keys/values
    struct Encoding {
        Encoded backbone;
        std::vector<torch::Tensor> z;  // Z_l
        Condition cond;
        torch::Tensor goal_hat;  // (B, S) normalised, when there is a pose decoder
    };
    Encoding encode(const Batch& b, bool frozen_backbone);
    // flow matching with F = flow_samples (tau, eps) pairs per observation sharing one encoding. tau (B, F) and
    // eps (B, F, H, A) may come from the caller (a shard of a global batch's draws); undefined: drawn here.
    // pose_count > 0 divides the summed pose error by it instead of by this batch's valid targets (a shard's
    // share of the global batch's valid targets, so the ranks' mean is the global batch's loss).
    Losses loss(const Batch& b, int flow_samples, double pose_weight, bool frozen_backbone,
                const torch::Tensor& tau = {}, const torch::Tensor& eps = {}, double pose_count = 0);
    // N Euler steps from the given noise (B, H, A); returns the normalised chunk (B, H, A).
    torch::Tensor sample(const Batch& b, const torch::Tensor& noise, torch::Tensor* goal_hat = nullptr);

    ModelConfig c;
    Backbone backbone{nullptr};
    Interface interface{nullptr};
    GoalEncoder goal_encoder{nullptr};
    PoseHead pose_decoder{nullptr};
    Expert expert{nullptr};
};
TORCH_MODULE(TorchPolicy);

// DiT-style initialisation (xavier linears, zero biases, 0.02 embeddings, zero adaLN and action_out); each
// part has its own seed so every variant with the same seed starts from the same backbone.
void init_weights(TorchPolicy& p, uint64_t seed);

// the parameters by checkpoint name, checked against expected_tensors(config).
std::map<std::string, torch::Tensor> named_tensors(TorchPolicy& p);
// copies tensors from a checkpoint into the parameters whose names start with prefix ("" = all, which must all be
// present); returns how many were copied. Throws Error for a shape mismatch.
int load_tensors(TorchPolicy& p, const Checkpoint& ck, const std::string& prefix = "");
// copies the parameters whose names start with prefix from one policy into another.
void copy_tensors(TorchPolicy& from, TorchPolicy& to, const std::string& prefix);
// writes the policy in the engine's checkpoint format.
void save_policy(TorchPolicy& p, const std::string& path, const Normalization& norm, const std::vector<std::string>& vocab,
                 const std::map<std::string, std::string>& extra);

}  // namespace lit::train
