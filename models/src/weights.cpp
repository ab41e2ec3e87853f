// weights.cpp - binds checkpoint tensors to the weight structs, refusing anything missing or mis-shaped.
#include "weights.h"

#include <set>

namespace lit {

namespace {

std::string shape_str(const std::vector<int64_t>& s) {
    std::string out = "(";
    for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
    return out + ")";
}

class Binder {
public:
    explicit Binder(const Checkpoint& c) : ckpt_(c) {}
    const float* raw(const std::string& name) const { return ckpt_.tensor(name).data; }
    Linear linear(const std::string& name) const {
        const auto& w = ckpt_.tensor(name + ".weight");
        return {w.data, raw(name + ".bias"), int(w.shape[0]), int(w.shape[1]), nullptr};
    }
    Norm norm(const std::string& name) const {
        const auto& w = ckpt_.tensor(name + ".weight");
        return {w.data, raw(name + ".bias"), int(w.shape[0])};
    }
    Mlp mlp(const std::string& name) const { return {linear(name + ".fc1"), linear(name + ".fc2")}; }

private:
    const Checkpoint& ckpt_;
};

}  // namespace

Weights bind_weights(const ModelConfig& c, const Checkpoint& ckpt) {
    std::set<std::string> expected;
    for (const auto& spec : expected_tensors(c)) {
        expected.insert(spec.name);
        auto it = ckpt.tensors().find(spec.name);
        if (it == ckpt.tensors().end())
            throw Error(ckpt.path() + ": tensor '" + spec.name + "' is missing (expected shape " +
                        shape_str(spec.shape) + ")");
        if (it->second.shape != spec.shape)
            throw Error(ckpt.path() + ": tensor '" + spec.name + "' has shape " + shape_str(it->second.shape) +
                        ", expected " + shape_str(spec.shape));
    }
    for (const auto& [name, view] : ckpt.tensors())
        if (!expected.count(name))
            throw Error(ckpt.path() + ": unexpected tensor '" + name + "' for conditioning " +
                        to_string(c.conditioning) + ", coupling " + to_string(c.coupling) + ", pose_decoder " +
                        to_string(c.pose_decoder));

    const Binder b(ckpt);
    Weights w;
    w.tok_embed = b.raw("backbone.tok_embed");
    w.lang_pos_embed = b.raw("backbone.lang_pos_embed");
    w.state_proj = b.linear("backbone.state_proj");
    w.patch_embed = b.linear("backbone.patch_embed");
    if (c.visual_stem == VisualStem::conv)
        for (int i = 0; i < c.stem_layers(); ++i) {
            Linear conv = b.linear("backbone.stem." + std::to_string(i));  // shape (c_out, c_in, 3, 3)
            conv.in = (i == 0 ? 3 : c.stem_channels(i - 1)) * 9;
            w.stem.push_back(conv);
            if (c.stem_groups > 0) w.stem_norm.push_back(b.norm("backbone.stem_norm." + std::to_string(i)));
        }
    w.pos_embed = b.raw("backbone.pos_embed");
    w.cam_embed = b.raw("backbone.cam_embed");
    for (int i = 0; i < c.n_layers; ++i) {
        const std::string p = "backbone.layers." + std::to_string(i);
        w.backbone.push_back({b.norm(p + ".ln1"), b.norm(p + ".ln2"), b.linear(p + ".attn.qkv"),
                              b.linear(p + ".attn.out"), b.mlp(p + ".mlp")});
    }
    if (c.uses_interface()) {
        w.latents = b.raw("interface.latents");
        for (int j = 0; j < c.interface_blocks(); ++j) {
            const std::string p = "interface.blocks." + std::to_string(j);
            auto ca = [&](const std::string& n) {
                return CrossAttention{b.linear(p + "." + n + ".q"), b.linear(p + "." + n + ".kv"),
                                      b.linear(p + "." + n + ".out")};
            };
            w.interface.push_back({b.norm(p + ".ln_sa"), b.norm(p + ".ln_sem_q"), b.norm(p + ".ln_sem_kv"),
                                   b.norm(p + ".ln_vis_q"), b.norm(p + ".ln_vis_kv"), b.linear(p + ".sa.qkv"),
                                   b.linear(p + ".sa.out"), ca("ca_sem"), ca("ca_vis")});
        }
    }
    if (c.conditioning == Conditioning::stage1) {
        w.goal_encoder = b.mlp("goal_encoder");
        w.goal_fc3 = b.linear("goal_encoder.fc3");
    }
    if (c.pose_decoder != PoseDecoder::none) {
        w.pose_ln = b.norm("pose_decoder.ln");
        w.pose_decoder = b.mlp("pose_decoder");
    }
    w.action_in = b.linear("expert.action_in");
    w.action_pos = b.raw("expert.action_pos");
    w.time_fc1 = b.linear("expert.time_mlp.fc1");
    w.time_fc2 = b.linear("expert.time_mlp.fc2");
    for (int i = 0; i < c.n_layers; ++i) {
        const std::string p = "expert.layers." + std::to_string(i);
        ExpertLayer e;
        e.ada = b.linear(p + ".ada");
        e.ln_cond = b.norm(p + ".ln_cond");
        if (c.coupling == Coupling::cross) {
            e.sa_qkv = b.linear(p + ".sa.qkv");
            e.sa_out = b.linear(p + ".sa.out");
            e.ca = {b.linear(p + ".ca.q"), b.linear(p + ".ca.kv"), b.linear(p + ".ca.out")};
        } else {
            e.attn_qkv = b.linear(p + ".attn.qkv");
            e.attn_cond_kv = b.linear(p + ".attn.cond_kv");
            e.attn_out = b.linear(p + ".attn.out");
        }
        e.mlp = b.mlp(p + ".mlp");
        w.expert.push_back(e);
    }
    w.final_ada = b.linear("expert.final_ada");
    w.action_out = b.linear("expert.action_out");
    return w;
}

void for_each_linear(Weights& w, const std::function<void(Linear&)>& fn) {
    const auto visit = [&](Linear& l) {
        if (l.weight) fn(l);  // a block the config does not have stays unbound
    };
    const auto mlp = [&](Mlp& m) { visit(m.fc1), visit(m.fc2); };
    const auto cross = [&](CrossAttention& a) { visit(a.q), visit(a.kv), visit(a.out); };
    visit(w.state_proj), visit(w.patch_embed);
    for (auto& l : w.stem) visit(l);
    for (auto& b : w.backbone) visit(b.qkv), visit(b.out), mlp(b.mlp);
    for (auto& b : w.interface) visit(b.sa_qkv), visit(b.sa_out), cross(b.ca_sem), cross(b.ca_vis);
    mlp(w.goal_encoder), visit(w.goal_fc3), mlp(w.pose_decoder);
    visit(w.action_in), visit(w.time_fc1), visit(w.time_fc2), visit(w.final_ada), visit(w.action_out);
    for (auto& e : w.expert) {
        visit(e.ada), visit(e.sa_qkv), visit(e.sa_out), cross(e.ca);
        visit(e.attn_qkv), visit(e.attn_cond_kv), visit(e.attn_out), mlp(e.mlp);
    }
}

}  // namespace lit
