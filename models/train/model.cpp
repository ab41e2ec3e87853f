// model.cpp - the LibTorch LIT policy. Each block mirrors its counterpart in models/src/forward.cpp.
#include "model.h"

#include "dataset.h"    // the patch rows <-> images of the convolutional stem
#include "precision.h"  // linear(): the layers' products, in bf16 under Bf16Products

#include <cmath>
#include <optional>

namespace lit::train {

namespace F = torch::nn::functional;
using torch::Tensor;

namespace {

torch::nn::LayerNorm layer_norm(int d) { return torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)); }
// adaLN's norm has no affine part
Tensor plain_norm(const Tensor& x) { return torch::layer_norm(x, {x.size(-1)}, Tensor(), {}, 1e-5); }
Tensor modulate(const Tensor& y, const Tensor& shift, const Tensor& scale) { return y * (1 + scale) + shift; }
Tensor cat_bias(const Tensor& a, const Tensor& b) { return torch::cat({a, b}, -1); }
// the bias of n always-valid keys, or undefined when the other part has no padding either
Tensor open_bias(const Tensor& like, int64_t B, int64_t n) { return torch::zeros({B, 1, 1, n}, like.options()); }

// openpi's posemb_sincos with the engine's double-precision arguments: tau (N) -> (N, d)
Tensor sincos(const Tensor& tau, int d) {
    const int half = d / 2;
    auto opts = torch::TensorOptions().dtype(torch::kFloat64).device(tau.device());
    Tensor fraction = half > 1 ? torch::arange(half, opts) / double(half - 1) : torch::zeros({half}, opts);
    Tensor period = 4e-3 * torch::pow(4.0 / 4e-3, fraction);
    Tensor arg = 2.0 * M_PI * tau.to(torch::kFloat64).unsqueeze(1) / period.unsqueeze(0);
    return torch::cat({torch::sin(arg), torch::cos(arg)}, 1).to(torch::kFloat32);
}

}  // namespace

MlpImpl::MlpImpl(int in, int hidden, int out, Activation a) : act(a) {
    fc1 = register_module("fc1", torch::nn::Linear(in, hidden));
    fc2 = register_module("fc2", torch::nn::Linear(hidden, out));
}
Tensor MlpImpl::forward(const Tensor& x) {
    const Tensor h = linear(fc1, x);
    return linear(fc2, act == Activation::gelu ? torch::gelu(h) : F::silu(h));
}

SelfAttentionImpl::SelfAttentionImpl(int d) {
    qkv = register_module("qkv", torch::nn::Linear(d, 3 * d));
    out = register_module("out", torch::nn::Linear(d, d));
}
Tensor SelfAttentionImpl::forward(const Tensor& x, const Tensor& key_bias, int n_heads) {
    const auto p = linear(qkv, x).chunk(3, -1);
    return linear(out, attend(p[0], p[1], p[2], key_bias, n_heads));
}

CrossAttentionImpl::CrossAttentionImpl(int d) {
    q = register_module("q", torch::nn::Linear(d, d));
    kv = register_module("kv", torch::nn::Linear(d, 2 * d));
    out = register_module("out", torch::nn::Linear(d, d));
}
Tensor CrossAttentionImpl::forward(const Tensor& x, const Tensor& src_kv, const Tensor& key_bias, int n_heads) {
    const auto p = src_kv.chunk(2, -1);
    return linear(out, attend(linear(q, x), p[0], p[1], key_bias, n_heads));
}

JointAttentionImpl::JointAttentionImpl(int d) {
    qkv = register_module("qkv", torch::nn::Linear(d, 3 * d));
    cond_kv = register_module("cond_kv", torch::nn::Linear(d, 2 * d));
    out = register_module("out", torch::nn::Linear(d, d));
}

BackboneLayerImpl::BackboneLayerImpl(const ModelConfig& c) {
    const int d = c.d_model;
    ln1 = register_module("ln1", layer_norm(d));
    attn = register_module("attn", SelfAttention(d));
    ln2 = register_module("ln2", layer_norm(d));
    mlp = register_module("mlp", Mlp(d, c.mlp_ratio * d, d));
}

BackboneImpl::BackboneImpl(const ModelConfig& config) : c(config) {
    const int d = c.d_model;
    tok_embed = register_parameter("tok_embed", torch::zeros({c.vocab_size, d}));
    lang_pos_embed = register_parameter("lang_pos_embed", torch::zeros({c.max_lang_tokens, d}));
    state_proj = register_module("state_proj", torch::nn::Linear(c.state_dim, d));
    stem = register_module("stem", torch::nn::ModuleList());
    if (c.visual_stem == VisualStem::conv)
        for (int i = 0, in = 3; i < c.stem_layers(); in = c.stem_channels(i++))
            stem->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(in, c.stem_channels(i), 3).stride(2).padding(1)));
    stem_norm = register_module("stem_norm", torch::nn::ModuleList());
    if (c.visual_stem == VisualStem::conv && c.stem_groups > 0)
        for (int i = 0; i < c.stem_layers(); ++i)
            stem_norm->push_back(torch::nn::GroupNorm(torch::nn::GroupNormOptions(c.stem_groups, c.stem_channels(i)).eps(1e-5)));
    patch_embed = register_module("patch_embed", torch::nn::Linear(c.token_in_dim(), d));
    pos_embed = register_parameter("pos_embed", torch::zeros({c.patches_per_camera(), d}));
    cam_embed = register_parameter("cam_embed", torch::zeros({int64_t(c.cameras.size()), d}));
    layers = register_module("layers", torch::nn::ModuleList());
    for (int i = 0; i < c.n_layers; ++i) layers->push_back(BackboneLayer(c));
}

Tensor BackboneImpl::visual_features(const Tensor& patches) {
    if (c.visual_stem == VisualStem::patch) return patches;
    // patch rows (B, n_cam P, p p 3) -> images (B n_cam, 3, s, s), convolutions, then one row per cell in the
    // patch order: (B n_cam, C, s/p, s/p) -> (B, n_cam P, C)
    const int64_t B = patches.size(0), n_cam = int64_t(c.cameras.size()), k = c.image_size / c.patch_size;
    Tensor x = patch_rows_to_images(patches, c);
    for (size_t i = 0; i < stem->size(); ++i) {
        x = stem[i]->as<torch::nn::Conv2dImpl>()->forward(x);
        if (!stem_norm->is_empty()) x = stem_norm[i]->as<torch::nn::GroupNormImpl>()->forward(x);
        x = torch::gelu(x);
    }
    return x.flatten(2).transpose(1, 2).reshape({B, n_cam * k * k, x.size(1)});
}

Encoded BackboneImpl::forward(const Batch& b, bool use_images) {
    const int64_t B = b.tokens.size(0), T = b.tokens.size(1), d = c.d_model;
    // rows [language (padded to T); state; visual]: attention does not depend on row order, so the padded
    // layout gives the engine's per-request result once padded keys are masked
    const Tensor lang = tok_embed.index_select(0, b.tokens.reshape({-1})).view({B, T, d}) + lang_pos_embed.slice(0, 0, T);
    std::vector<Tensor> rows = {lang, linear(state_proj, b.state).unsqueeze(1)};
    Encoded e;
    e.sem_mask = torch::cat({b.lang_mask.to(torch::kFloat32), torch::ones({B, 1}, b.state.options())}, 1);
    e.sem_bias = torch::zeros_like(e.sem_mask).masked_fill(e.sem_mask == 0, -INFINITY).view({B, 1, 1, T + 1});
    Tensor bias = e.sem_bias;
    int64_t V = 0;
    if (use_images) {
        const int64_t P = c.patches_per_camera();
        V = b.patches.size(1);
        const Tensor where = pos_embed.repeat({int64_t(c.cameras.size()), 1}) + cam_embed.repeat_interleave(P, 0);
        rows.push_back(linear(patch_embed, visual_features(b.patches)) + where);
        bias = cat_bias(bias, open_bias(bias, B, V));
    }
    Tensor x = torch::cat(rows, 1);
    for (const auto& m : *layers) {
        auto& L = *(m->as<BackboneLayerImpl>());
        x = x + L.attn(L.ln1(x), bias, c.n_heads);
        x = x + L.mlp(L.ln2(x));
        e.sem.push_back(x.slice(1, 0, T + 1));
        e.vis.push_back(use_images ? x.slice(1, T + 1) : Tensor());
    }
    return e;
}

InterfaceBlockImpl::InterfaceBlockImpl(int d) {
    ln_sa = register_module("ln_sa", layer_norm(d));
    sa = register_module("sa", SelfAttention(d));
    ln_sem_q = register_module("ln_sem_q", layer_norm(d));
    ln_sem_kv = register_module("ln_sem_kv", layer_norm(d));
    ca_sem = register_module("ca_sem", CrossAttention(d));
    ln_vis_q = register_module("ln_vis_q", layer_norm(d));
    ln_vis_kv = register_module("ln_vis_kv", layer_norm(d));
    ca_vis = register_module("ca_vis", CrossAttention(d));
}

InterfaceImpl::InterfaceImpl(const ModelConfig& config) : c(config) {
    latents = register_parameter("latents", torch::zeros({c.n_latents, c.d_model}));
    blocks = register_module("blocks", torch::nn::ModuleList());
    for (int j = 0; j < c.interface_blocks(); ++j) blocks->push_back(InterfaceBlock(c.d_model));
}

std::vector<Tensor> InterfaceImpl::forward(const Encoded& e) {
    const int64_t B = e.sem[0].size(0);
    Tensor z = latents.unsqueeze(0).expand({B, c.n_latents, c.d_model});
    std::vector<Tensor> out;
    for (int l = 0; l < c.n_layers; ++l) {
        auto& I = *(blocks[l / c.interface_share]->as<InterfaceBlockImpl>());  // q(l) = ceil(l / m)
        z = z + I.sa(I.ln_sa(z), Tensor(), c.n_heads);
        z = z + I.ca_sem(I.ln_sem_q(z), linear(I.ca_sem->kv, I.ln_sem_kv(e.sem[l])), e.sem_bias, c.n_heads);
        z = z + I.ca_vis(I.ln_vis_q(z), linear(I.ca_vis->kv, I.ln_vis_kv(e.vis[l])), Tensor(), c.n_heads);
        out.push_back(z);
    }
    return out;
}

GoalEncoderImpl::GoalEncoderImpl(const ModelConfig& c) : n_tokens(c.n_goal_tokens) {
    fc1 = register_module("fc1", torch::nn::Linear(c.state_dim, c.d_model));
    fc2 = register_module("fc2", torch::nn::Linear(c.d_model, c.d_model));
    fc3 = register_module("fc3", torch::nn::Linear(c.d_model, c.n_goal_tokens * c.d_model));
}
Tensor GoalEncoderImpl::forward(const Tensor& g) {
    return linear(fc3, torch::gelu(linear(fc2, torch::gelu(linear(fc1, g))))).view({g.size(0), n_tokens, -1});
}

PoseHeadImpl::PoseHeadImpl(const ModelConfig& c) {
    ln = register_module("ln", layer_norm(c.d_model));
    fc1 = register_module("fc1", torch::nn::Linear(c.d_model, c.d_model));
    fc2 = register_module("fc2", torch::nn::Linear(c.d_model, c.state_dim));
}
Tensor PoseHeadImpl::forward(const Tensor& f, const Tensor& row_mask) {
    // mean over the real rows of LN(F)
    const Tensor n = ln(f);
    const Tensor pooled = row_mask.defined()
                              ? (n * row_mask.unsqueeze(-1)).sum(1) / row_mask.sum(1, true)
                              : n.mean(1);
    return linear(fc2, torch::gelu(linear(fc1, pooled)));
}

ExpertLayerImpl::ExpertLayerImpl(const ModelConfig& c) {
    const int d = c.d_model;
    const bool cross = c.coupling == Coupling::cross;
    ada = register_module("ada", torch::nn::Linear(d, (cross ? 9 : 6) * d));
    ln_cond = register_module("ln_cond", layer_norm(d));
    if (cross) {
        sa = register_module("sa", SelfAttention(d));
        ca = register_module("ca", CrossAttention(d));
    } else {
        attn = register_module("attn", JointAttention(d));
    }
    mlp = register_module("mlp", Mlp(d, c.mlp_ratio * d, d));
}
Tensor ExpertLayerImpl::cond_kv(const Tensor& c) { return linear(ca ? ca->kv : attn->cond_kv, ln_cond(c)); }

ExpertImpl::ExpertImpl(const ModelConfig& config) : c(config) {
    const int d = c.d_model;
    action_in = register_module("action_in", torch::nn::Linear(c.action_dim, d));
    action_pos = register_parameter("action_pos", torch::zeros({c.horizon, d}));
    time_mlp = register_module("time_mlp", Mlp(d, d, d, Activation::silu));
    layers = register_module("layers", torch::nn::ModuleList());
    for (int i = 0; i < c.n_layers; ++i) layers->push_back(ExpertLayer(c));
    final_ada = register_module("final_ada", torch::nn::Linear(d, 2 * d));
    action_out = register_module("action_out", torch::nn::Linear(d, c.action_dim));
}

Tensor ExpertImpl::forward(const Tensor& a_tau, const Tensor& tau, const Condition& cond) {
    const int64_t B = a_tau.size(0), Fs = a_tau.size(1), H = c.horizon, d = c.d_model, BF = B * Fs;
    const int nh = c.n_heads;
    Tensor x = linear(action_in, a_tau.reshape({BF, H, c.action_dim})) + action_pos;
    const Tensor t = F::silu(time_mlp(sincos(tau.reshape({BF}), int(d))));  // SiLU(t) feeds every adaLN

    auto mlp_block = [&](ExpertLayerImpl& E, const Tensor& shift, const Tensor& scale, const Tensor& gate) {
        x = x + gate * E.mlp(modulate(plain_norm(x), shift, scale));
    };
    for (int l = 0; l < c.n_layers; ++l) {
        auto& E = *(layers[l]->as<ExpertLayerImpl>());
        const auto m = linear(E.ada, t).unsqueeze(1).chunk(c.coupling == Coupling::cross ? 9 : 6, -1);  // (BF, 1, d) each
        const Tensor h = modulate(plain_norm(x), m[0], m[1]);
        if (c.coupling == Coupling::cross) {
            x = x + m[2] * E.sa(h, Tensor(), nh);
            // cross-attention is independent per query, so the F chunks of an observation query its
            // condition together: (B, F H, d) against the once-computed keys/values
            const Tensor hq = modulate(plain_norm(x), m[3], m[4]).reshape({B, Fs * H, d});
            x = x + m[5] * E.ca(hq, cond.kv[l], cond.bias, nh).reshape({BF, H, d});
            mlp_block(E, m[6], m[7], m[8]);
        } else {
            const auto qkv = linear(E.attn->qkv, h).chunk(3, -1);
            const int64_t C = cond.kv[l].size(1);
            const auto ckv = cond.kv[l].unsqueeze(1).expand({B, Fs, C, 2 * d}).reshape({BF, C, 2 * d}).chunk(2, -1);
            Tensor bias;
            if (cond.bias.defined())
                bias = cat_bias(cond.bias, open_bias(cond.bias, B, H)).repeat_interleave(Fs, 0);
            const Tensor att = attend(qkv[0], torch::cat({ckv[0], qkv[1]}, 1), torch::cat({ckv[1], qkv[2]}, 1), bias, nh);
            x = x + m[2] * linear(E.attn->out, att);
            mlp_block(E, m[3], m[4], m[5]);
        }
    }
    const auto f = linear(final_ada, t).unsqueeze(1).chunk(2, -1);
    return linear(action_out, modulate(plain_norm(x), f[0], f[1])).view({B, Fs, H, c.action_dim});
}

TorchPolicyImpl::TorchPolicyImpl(const ModelConfig& config) : c(config) {
    backbone = register_module("backbone", Backbone(c));
    if (c.uses_interface()) interface = register_module("interface", Interface(c));
    if (c.conditioning == Conditioning::stage1) goal_encoder = register_module("goal_encoder", GoalEncoder(c));
    if (c.pose_decoder != PoseDecoder::none) pose_decoder = register_module("pose_decoder", PoseHead(c));
    expert = register_module("expert", Expert(c));
}

TorchPolicyImpl::Encoding TorchPolicyImpl::encode(const Batch& b, bool frozen_backbone) {
    Encoding enc;
    {
        // a frozen backbone runs without building a graph
        std::optional<torch::NoGradGuard> no_grad;
        if (frozen_backbone) no_grad.emplace();
        enc.backbone = backbone(b, c.uses_images());
    }
    const Encoded& e = enc.backbone;
    if (interface) enc.z = interface(e);
    const int64_t B = b.tokens.size(0);
    Tensor goal_tokens;
    if (goal_encoder) goal_tokens = goal_encoder(b.goal);

    Tensor bias;  // key bias of C_l, the same for every layer
    switch (c.conditioning) {
        case Conditioning::baseline: bias = cat_bias(e.sem_bias, open_bias(e.sem_bias, B, e.vis[0].size(1))); break;
        case Conditioning::stage1: bias = cat_bias(e.sem_bias, open_bias(e.sem_bias, B, goal_tokens.size(1))); break;
        case Conditioning::language_state: bias = e.sem_bias; break;
        case Conditioning::lit:
        case Conditioning::lit_direct_visual: break;  // latents and visual rows are never padded
    }
    enc.cond.bias = bias;
    for (int l = 0; l < c.n_layers; ++l) {
        Tensor cl;
        switch (c.conditioning) {
            case Conditioning::baseline: cl = torch::cat({e.sem[l], e.vis[l]}, 1); break;
            case Conditioning::stage1: cl = torch::cat({e.sem[l], goal_tokens}, 1); break;
            case Conditioning::language_state: cl = e.sem[l]; break;
            case Conditioning::lit: cl = enc.z[l]; break;
            case Conditioning::lit_direct_visual: cl = torch::cat({enc.z[l], e.vis[l]}, 1); break;
        }
        enc.cond.kv.push_back(expert->layers[l]->as<ExpertLayerImpl>()->cond_kv(cl));
    }
    if (pose_decoder) {
        const int L = c.n_layers - 1;
        if (c.pose_decoder == PoseDecoder::latent)
            enc.goal_hat = pose_decoder(enc.z[L], Tensor());
        else
            enc.goal_hat = pose_decoder(torch::cat({e.sem[L], e.vis[L]}, 1),
                                        torch::cat({e.sem_mask, torch::ones({B, e.vis[L].size(1)}, e.sem_mask.options())}, 1));
    }
    return enc;
}

Losses TorchPolicyImpl::loss(const Batch& b, int flow_samples, double pose_weight, bool frozen_backbone,
                             const Tensor& given_tau, const Tensor& given_eps, double pose_count) {
    const Encoding enc = encode(b, frozen_backbone);
    const int64_t B = b.tokens.size(0);
    // flow matching, tau = 1 is data: A_tau = (1 - tau) eps + tau A, target A - eps
    const Tensor tau = given_tau.defined() ? given_tau : torch::rand({B, flow_samples}, b.state.options());
    const Tensor eps =
        given_eps.defined() ? given_eps : torch::randn({B, flow_samples, c.horizon, c.action_dim}, b.state.options());
    const Tensor target = b.actions.unsqueeze(1);
    const Tensor tt = tau.view({B, flow_samples, 1, 1});
    const Tensor v = expert(eps + tt * (target - eps), tau, enc.cond);
    Losses out;
    out.action = (v - (target - eps)).square().mean();
    out.total = out.action;
    if (enc.goal_hat.defined()) {
        // normalised state space, averaged over valid targets
        const Tensor per = (enc.goal_hat - b.goal).square().mean(-1);
        out.pose = pose_count > 0 ? (per * b.goal_valid).sum() / pose_count
                                  : (per * b.goal_valid).sum() / b.goal_valid.sum().clamp_min(1.0);
        out.total = out.total + pose_weight * out.pose;
    }
    return out;
}

Tensor TorchPolicyImpl::sample(const Batch& b, const Tensor& noise, Tensor* goal_hat) {
    torch::NoGradGuard no_grad;
    const Encoding enc = encode(b, true);
    const int64_t B = noise.size(0);
    Tensor a = noise.unsqueeze(1);
    for (int i = 0; i < c.flow_steps; ++i) {
        const Tensor tau = torch::full({B, 1}, float(i) / float(c.flow_steps), noise.options());
        a = a + expert(a, tau, enc.cond) / float(c.flow_steps);
    }
    if (goal_hat) *goal_hat = enc.goal_hat;
    return a.squeeze(1);
}

void init_weights(TorchPolicy& p, uint64_t seed) {
    torch::NoGradGuard no_grad;
    auto init = [&](const std::shared_ptr<torch::nn::Module>& part, uint64_t part_seed, bool zero_ada) {
        torch::manual_seed(seed * 7919 + part_seed);
        for (auto& kv : part->named_parameters(true)) {
            const std::string& name = kv.key();
            Tensor& t = kv.value();
            const bool is_linear = name.ends_with(".weight") && t.dim() >= 2;  // linear or conv kernel
            if (zero_ada && (name.rfind("final_ada.", 0) == 0 || name.rfind("action_out.", 0) == 0 ||
                             name.find(".ada.") != std::string::npos))
                t.zero_();  // adaLN-Zero: every expert block starts as the identity, the output at zero
            else if (name.ends_with(".bias")) t.zero_();
            else if (is_linear) torch::nn::init::xavier_uniform_(t);
            else if (name.ends_with(".weight")) t.fill_(1.0f);  // layer norm gains
            else t.normal_(0.0, 0.02);  // embeddings, positions, latents
        }
    };
    init(p->backbone.ptr(), 1, false);
    if (p->interface) init(p->interface.ptr(), 2, false);
    if (p->goal_encoder) init(p->goal_encoder.ptr(), 3, false);
    if (p->pose_decoder) init(p->pose_decoder.ptr(), 4, false);
    init(p->expert.ptr(), 5, true);
}

std::map<std::string, Tensor> named_tensors(TorchPolicy& p) {
    std::map<std::string, Tensor> out;
    for (auto& kv : p->named_parameters(true)) out[kv.key()] = kv.value();
    const auto specs = expected_tensors(p->c);
    for (const auto& s : specs) {
        auto it = out.find(s.name);
        if (it == out.end()) throw Error("trainer model lacks tensor '" + s.name + "'");
        if (it->second.sizes().vec() != s.shape) throw Error("trainer tensor '" + s.name + "' has the wrong shape");
    }
    if (out.size() != specs.size()) throw Error("trainer model has tensors the checkpoint format does not know");
    return out;
}

int load_tensors(TorchPolicy& p, const Checkpoint& ck, const std::string& prefix) {
    torch::NoGradGuard no_grad;
    int n = 0;
    for (auto& [name, t] : named_tensors(p)) {
        if (name.rfind(prefix, 0) != 0) continue;
        auto it = ck.tensors().find(name);
        if (it == ck.tensors().end()) {
            if (prefix.empty()) throw Error(ck.path() + ": tensor '" + name + "' is missing");
            continue;
        }
        if (it->second.shape != t.sizes().vec())
            throw Error(ck.path() + ": tensor '" + name + "' has another shape than the model's");
        t.copy_(torch::from_blob(const_cast<float*>(it->second.data), t.sizes(), torch::kFloat32));
        ++n;
    }
    return n;
}

void copy_tensors(TorchPolicy& from, TorchPolicy& to, const std::string& prefix) {
    torch::NoGradGuard no_grad;
    const auto src = named_tensors(from);
    for (auto& [name, t] : named_tensors(to))
        if (name.rfind(prefix, 0) == 0) t.copy_(src.at(name));
}

void save_policy(TorchPolicy& p, const std::string& path, const Normalization& norm, const std::vector<std::string>& vocab,
                 const std::map<std::string, std::string>& extra) {
    const auto named = named_tensors(p);
    std::vector<Tensor> keep;
    std::vector<TensorData> tensors;
    for (const auto& s : expected_tensors(p->c)) {
        keep.push_back(named.at(s.name).detach().to(torch::kCPU).contiguous());
        tensors.push_back({s.name, s.shape, {keep.back().data_ptr<float>(), size_t(keep.back().numel())}});
    }
    write_checkpoint(path, tensors, policy_metadata(p->c, norm, vocab, extra));
}

}  // namespace lit::train
