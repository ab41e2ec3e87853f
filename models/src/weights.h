// weights.h - one struct per block, fields named like the checkpoint's tensors (docs/model.md).
#pragma once

#include "layers.h"
#include "lit/checkpoint.h"
#include "lit/config.h"

#include <functional>
#include <vector>

namespace lit {

struct Mlp {
    Linear fc1, fc2;
};

struct BackboneLayer {
    Norm ln1, ln2;
    Linear qkv, out;  // attn.qkv, attn.out
    Mlp mlp;
};

struct CrossAttention {
    Linear q, kv, out;
};

struct InterfaceBlock {
    Norm ln_sa, ln_sem_q, ln_sem_kv, ln_vis_q, ln_vis_kv;
    Linear sa_qkv, sa_out;
    CrossAttention ca_sem, ca_vis;
};

struct ExpertLayer {
    Linear ada;     // (9d or 6d, d): shift, scale, gate per sub-layer
    Norm ln_cond;
    Linear sa_qkv, sa_out;  // cross coupling: self-attention over actions
    CrossAttention ca;      // cross coupling: cross-attention to C_l
    Linear attn_qkv, attn_cond_kv, attn_out;  // joint coupling
    Mlp mlp;
};

struct Weights {
    // backbone
    const float* tok_embed = nullptr;       // (vocab, d)
    const float* lang_pos_embed = nullptr;  // (max_lang_tokens, d)
    Linear state_proj, patch_embed;
    std::vector<Linear> stem;          // conv stem: stem.i, (c_out, 9 c_in) views of the 3x3 kernels
    std::vector<Norm> stem_norm;       // conv stem with stem_groups: stem_norm.i, GroupNorm's per-channel affine
    const float* pos_embed = nullptr;  // (P, d)
    const float* cam_embed = nullptr;  // (n_cam, d)
    std::vector<BackboneLayer> backbone;
    // latent interface
    const float* latents = nullptr;  // (K, d)
    std::vector<InterfaceBlock> interface;
    // goal encoder and pose decoder
    Mlp goal_encoder;
    Linear goal_fc3;
    Norm pose_ln;
    Mlp pose_decoder;
    // action expert
    Linear action_in, time_fc1, time_fc2, final_ada, action_out;
    const float* action_pos = nullptr;  // (H, d)
    std::vector<ExpertLayer> expert;
};

// checks that the checkpoint holds exactly the config's tensors with their shapes, then binds them.
Weights bind_weights(const ModelConfig& config, const Checkpoint& ckpt);

// calls fn on every bound Linear of the weights (the products the bf16 precision converts).
void for_each_linear(Weights& w, const std::function<void(Linear&)>& fn);

}  // namespace lit
