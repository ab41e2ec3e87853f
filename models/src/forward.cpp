// forward.cpp - the LIT policy forward pass (docs/model.md), batched: requests are stacked along the rows,
// linear layers run once over all rows, attention runs per request.
#include "forward.h"

#include "bf16.h"
#include "lit/error.h"

#include <utility>

namespace lit {

namespace {

// a block of rows per request, to be concatenated into conditioning or decoder inputs.
struct RowBlock {
    const MatMap& rows;
    const Segments& seg;
};

// out rows of request b = [part_0 rows of b; part_1 rows of b; ...]; seg receives the per-request lengths.
MatMap gather(std::initializer_list<RowBlock> parts, Buffer& buffer, Segments& seg, int cols) {
    seg.clear();
    const int B = parts.begin()->seg.size();
    for (int b = 0; b < B; ++b) {
        int n = 0;
        for (const auto& p : parts) n += p.seg.length[b];
        seg.add(n);
    }
    MatMap out = buffer.view(seg.total, cols);
    for (int b = 0; b < B; ++b) {
        int row = seg.offset[b];
        for (const auto& p : parts) {
            out.middleRows(row, p.seg.length[b]) = p.rows.middleRows(p.seg.offset[b], p.seg.length[b]);
            row += p.seg.length[b];
        }
    }
    return out;
}

void set_uniform(Segments& seg, int B, int n) {
    seg.clear();
    for (int b = 0; b < B; ++b) seg.add(n);
}

// counts its scope as `part` in times, then goes back to the part it was inside; nothing when times is null
class Timed {
public:
    Timed(PartTimes* times, Part part) : times_(times), outer_(times ? times->enter(part) : Part::count) {}
    ~Timed() {
        if (times_) times_->enter(outer_);
    }
    Timed(const Timed&) = delete;
    Timed& operator=(const Timed&) = delete;

private:
    PartTimes* times_;
    Part outer_;
};

// the attention kernel (layers.h), timed as its own part
void attend(Workspace& ws, const ConstMatRef& q, const Segments& q_seg, const ConstMatRef& k, const ConstMatRef& v,
            const Segments& kv_seg, int n_heads, MatRef out, RowMat* weights = nullptr) {
    Timed timed(ws.times, Part::attention);
    attention(q, q_seg, k, v, kv_seg, n_heads, out, weights);
}

}  // namespace

double PartFlops::total() const {
    double t = 0;
    for (double f : flops) t += f;
    return t;
}

Part PartTimes::enter(Part p) {
    const auto now = std::chrono::steady_clock::now();
    if (current_ != Part::count) seconds[size_t(current_)] += std::chrono::duration<double>(now - since_).count();
    since_ = now;
    return std::exchange(current_, p);
}

Model::Model(const ModelConfig& config, const Checkpoint& checkpoint, Precision precision)
    : config_(config), w_(bind_weights(config, checkpoint)) {
    if (precision == Precision::bf16) convert_to_bf16();
    precompute_time_conditioning();
}

void Model::convert_to_bf16() {
    if (const std::string why = bf16_unavailable(); !why.empty()) throw Error("precision bf16: " + why);
    for_each_linear(w_, [&](Linear& l) {
        bf16_weights_.push_back(pack_bf16(l.weight, l.out, l.in));
        l.bf16 = bf16_weights_.back().get();
    });
}

void Model::encode(std::span<const Prepared> batch, Workspace& ws) const {
    backbone(batch, ws);
    // the interface's part also holds what feeds the expert: the C_l keys/values and the pose decoder
    Timed timed(ws.times, Part::interface);
    if (config_.uses_interface()) latent_interface(ws);
    build_conditioning(batch, ws);
    if (config_.pose_decoder != PoseDecoder::none) pose_decoder(ws);
}

void Model::backbone(std::span<const Prepared> batch, Workspace& ws) const {
    Timed timed(ws.times, Part::backbone);
    const int d = config_.d_model, B = int(batch.size()), S = config_.state_dim;
    const int P = config_.patches_per_camera(), V = config_.uses_images() ? config_.visual_tokens() : 0;
    ws.seq.clear(), ws.sem.clear(), ws.vis.clear();
    for (const auto& p : batch) {
        const int T = int(p.tokens.size());
        ws.seq.add(T + 1 + V), ws.sem.add(T + 1), ws.vis.add(V);
    }
    const int N = ws.seq.total;
    MatMap x = ws.x.view(N, d);

    // language rows: token embedding + language position embedding
    const ConstMatMap tok(w_.tok_embed, config_.vocab_size, d), lpos(w_.lang_pos_embed, config_.max_lang_tokens, d);
    for (int b = 0; b < B; ++b)
        for (size_t t = 0; t < batch[b].tokens.size(); ++t)
            x.row(ws.seq.offset[b] + int(t)) = tok.row(batch[b].tokens[t]) + lpos.row(int(t));

    // state row: (B, S) @ W_s^T -> (B, d)
    MatMap states = ws.small_in.view(B, S), state_rows = ws.small_out.view(B, d);
    for (int b = 0; b < B; ++b) states.row(b) = Eigen::Map<const RowVec>(batch[b].state.data(), S);
    linear(w_.state_proj, states, state_rows);
    for (int b = 0; b < B; ++b) x.row(ws.seq.offset[b] + ws.sem.length[b] - 1) = state_rows.row(b);

    // visual rows: stem features (B V, token_in_dim) @ W_p^T + position + camera embedding
    if (V > 0) {
        Timed stem(ws.times, Part::stem);
        MatMap emb = ws.att.view(B * V, d);
        linear(w_.patch_embed, visual_features(batch, ws), emb);
        const ConstMatMap pos(w_.pos_embed, P, d), cam(w_.cam_embed, int(config_.cameras.size()), d);
        for (int b = 0; b < B; ++b)
            for (int v = 0; v < V; ++v)
                x.row(ws.seq.offset[b] + ws.sem.length[b] + v) = emb.row(b * V + v) + pos.row(v % P) + cam.row(v / P);
    }

    // L pre-norm transformer layers; H_l^sem and H_l^vis are gathered after each
    ws.h_sem.resize(config_.n_layers), ws.h_vis.resize(config_.n_layers);
    const int M = config_.mlp_ratio * d;
    Segments sem_rows, vis_rows;  // where the language+state and visual rows sit inside ws.seq
    for (int b = 0; b < B; ++b) {
        sem_rows.offset.push_back(ws.seq.offset[b]), sem_rows.length.push_back(ws.sem.length[b]);
        vis_rows.offset.push_back(ws.seq.offset[b] + ws.sem.length[b]), vis_rows.length.push_back(V);
    }
    for (int l = 0; l < config_.n_layers; ++l) {
        const BackboneLayer& L = w_.backbone[l];
        MatMap h = ws.h.view(N, d), qkv = ws.qkv.view(N, 3 * d), att = ws.att.view(N, d), m = ws.mlp.view(N, M);
        layer_norm(L.ln1, x, h);
        linear(L.qkv, h, qkv);
        attend(ws, qkv.leftCols(d), ws.seq, qkv.middleCols(d, d), qkv.rightCols(d), ws.seq, config_.n_heads, att);
        linear(L.out, att, h);
        x += h;
        layer_norm(L.ln2, x, h);
        linear(L.mlp.fc1, h, m);
        gelu(m);
        linear(L.mlp.fc2, m, h);
        x += h;
        Segments unused;
        gather({{x, sem_rows}}, ws.h_sem[l], unused, d);
        gather({{x, vis_rows}}, ws.h_vis[l], unused, d);
    }
}

MatMap Model::visual_features(std::span<const Prepared> batch, Workspace& ws) const {
    const int B = int(batch.size()), V = config_.visual_tokens();
    if (config_.visual_stem == VisualStem::patch) {
        // the patch rows themselves: (B V, patch_dim)
        MatMap patches = ws.mlp.view(B * V, config_.patch_dim());
        for (int b = 0; b < B; ++b) patches.middleRows(b * V, V) = batch[b].patches;
        return patches;
    }
    // conv stem over n = B n_cam images: patch rows back to HWC pixels (n s s, 3), then per layer
    // x (n h w, c_in) -> GELU(GN(conv3x3_s2(x))) (n h/2 w/2, c_out), GN only with stem_groups; the last map has one cell per patch,
    // rows (b, camera, patch) in the patch order, so it lines up with the position and camera embeddings
    const int s = config_.image_size, p = config_.patch_size, per_side = s / p, P = config_.patches_per_camera();
    const int n = B * int(config_.cameras.size());
    MatMap x = ws.stem_in.view(int64_t(n) * s * s, 3);
    for (int b = 0; b < B; ++b)
        for (int v = 0; v < V; ++v) {
            const int img = b * int(config_.cameras.size()) + v / P, py = (v % P) / per_side, px = (v % P) % per_side;
            const float* patch = batch[b].patches.row(v).data();  // (row, column, channel) inside the patch
            for (int r = 0; r < p; ++r)
                for (int c = 0; c < p; ++c)
                    x.row((int64_t(img) * s + py * p + r) * s + px * p + c) = Eigen::Map<const RowVec>(patch + (r * p + c) * 3, 3);
        }
    int h = s;
    Buffer *in = &ws.stem_in, *out = &ws.stem_out;
    for (int i = 0; i < config_.stem_layers(); ++i, h /= 2) {
        const Linear& conv = w_.stem[i];
        const MatMap src = in->view(int64_t(n) * h * h, conv.in / 9);
        MatMap cols = ws.stem_cols.view(int64_t(n) * (h / 2) * (h / 2), conv.in);
        MatMap dst = out->view(int64_t(n) * (h / 2) * (h / 2), conv.out);
        conv3x3_s2(conv, src, n, h, h, cols, dst);
        if (config_.stem_groups > 0) group_norm(w_.stem_norm[i], config_.stem_groups, n, dst);
        gelu(dst);
        std::swap(in, out);
    }
    return in->view(int64_t(B) * V, config_.token_in_dim());
}

void Model::latent_interface(Workspace& ws) const {
    const int d = config_.d_model, K = config_.n_latents, B = ws.seq.size(), BK = B * K;
    set_uniform(ws.lat, B, K);
    MatMap z = ws.z.view(BK, d);
    for (int b = 0; b < B; ++b) z.middleRows(b * K, K) = ConstMatMap(w_.latents, K, d);

    ws.z_layers.resize(config_.n_layers);
    if (ws.probe) ws.probe->latent_to_visual.resize(config_.n_layers);
    for (int l = 0; l < config_.n_layers; ++l) {
        const InterfaceBlock& I = w_.interface[l / config_.interface_share];  // q(l) = ceil(l / m), 1-based
        MatMap h = ws.h.view(BK, d), qkv = ws.qkv.view(BK, 3 * d), att = ws.att.view(BK, d);
        // Z = Z + SA(LN(Z))
        layer_norm(I.ln_sa, z, h);
        linear(I.sa_qkv, h, qkv);
        attend(ws, qkv.leftCols(d), ws.lat, qkv.middleCols(d, d), qkv.rightCols(d), ws.lat, config_.n_heads, att);
        linear(I.sa_out, att, h);
        z += h;
        // Z = Z + CA(LN_q(Z); LN_kv(H)): latents are queries, backbone rows keys and values
        auto cross = [&](const Norm& ln_q, const Norm& ln_kv, const CrossAttention& ca, Buffer& src_buf,
                         const Segments& src, RowMat* weights) {
            MatMap src_rows = src_buf.view(src.total, d), src_norm = ws.mlp.view(src.total, d);
            MatMap kv = ws.kv.view(src.total, 2 * d), q = ws.qkv.view(BK, d);
            layer_norm(ln_kv, src_rows, src_norm);
            linear(ca.kv, src_norm, kv);
            layer_norm(ln_q, z, h);
            linear(ca.q, h, q);
            attend(ws, q, ws.lat, kv.leftCols(d), kv.rightCols(d), src, config_.n_heads, att, weights);
            linear(ca.out, att, h);
            z += h;
        };
        cross(I.ln_sem_q, I.ln_sem_kv, I.ca_sem, ws.h_sem[l], ws.sem, nullptr);
        cross(I.ln_vis_q, I.ln_vis_kv, I.ca_vis, ws.h_vis[l], ws.vis, ws.probe ? &ws.probe->latent_to_visual[l] : nullptr);
        Segments unused;
        gather({{z, ws.lat}}, ws.z_layers[l], unused, d);
    }
}

void Model::build_conditioning(std::span<const Prepared> batch, Workspace& ws) const {
    const int d = config_.d_model, B = int(batch.size()), L = config_.n_layers;
    // goal tokens G = fc3(GELU(fc2(GELU(fc1(g))))) (B, n_goal d), read as (B n_goal, d)
    const int G = config_.conditioning == Conditioning::stage1 ? config_.n_goal_tokens : 0;
    Segments goal_seg;
    set_uniform(goal_seg, B, G);
    MatMap goal_tokens = ws.goal_tokens.view(B * G, d);
    if (G > 0) {
        MatMap g = ws.small_in.view(B, config_.state_dim), h1 = ws.small_out.view(B, d), h2 = ws.att.view(B, d);
        for (int b = 0; b < B; ++b) g.row(b) = Eigen::Map<const RowVec>(batch[b].goal.data(), config_.state_dim);
        linear(w_.goal_encoder.fc1, g, h1);
        gelu(h1);
        linear(w_.goal_encoder.fc2, h1, h2);
        gelu(h2);
        linear(w_.goal_fc3, h2, MatMap(goal_tokens.data(), B, G * d));
    }

    ws.cond.resize(L), ws.cond_kv.resize(L);
    for (int l = 0; l < L; ++l) {
        const MatMap sem = ws.h_sem[l].view(ws.sem.total, d), vis = ws.h_vis[l].view(ws.vis.total, d);
        const MatMap z = ws.z_layers.empty() ? MatMap(nullptr, 0, d) : ws.z_layers[l].view(ws.lat.total, d);
        const MatMap c = [&]() -> MatMap {
            switch (config_.conditioning) {
                case Conditioning::baseline: return gather({{sem, ws.sem}, {vis, ws.vis}}, ws.cond[l], ws.cond_seg, d);
                case Conditioning::stage1:
                    return gather({{sem, ws.sem}, {goal_tokens, goal_seg}}, ws.cond[l], ws.cond_seg, d);
                case Conditioning::language_state: return gather({{sem, ws.sem}}, ws.cond[l], ws.cond_seg, d);
                case Conditioning::lit: return gather({{z, ws.lat}}, ws.cond[l], ws.cond_seg, d);
                case Conditioning::lit_direct_visual:
                    return gather({{z, ws.lat}, {vis, ws.vis}}, ws.cond[l], ws.cond_seg, d);
            }
            throw Error("unknown conditioning");
        }();
        // keys and values of C_l for expert layer l, computed once and reused by all N steps
        const ExpertLayer& E = w_.expert[l];
        MatMap norm = ws.h.view(ws.cond_seg.total, d), kv = ws.cond_kv[l].view(ws.cond_seg.total, 2 * d);
        layer_norm(E.ln_cond, c, norm);
        linear(config_.coupling == Coupling::cross ? E.ca.kv : E.attn_cond_kv, norm, kv);
    }
}

MatMap Model::conditioning(Workspace& ws, int layer) const {
    return ws.cond[layer].view(ws.cond_seg.total, config_.d_model);
}

void Model::pose_decoder(Workspace& ws) const {
    // g_hat = fc2(GELU(fc1(mean_rows(LN(F))))), F = Z_L or all of H_L
    const int d = config_.d_model, B = ws.seq.size(), L = config_.n_layers;
    const bool latent = config_.pose_decoder == PoseDecoder::latent;
    Segments backbone_seg;
    const MatMap sem = ws.h_sem[L - 1].view(ws.sem.total, d), vis = ws.h_vis[L - 1].view(ws.vis.total, d);
    const MatMap f = latent ? ws.z_layers[L - 1].view(ws.lat.total, d)
                            : gather({{sem, ws.sem}, {vis, ws.vis}}, ws.att, backbone_seg, d);
    const Segments& seg = latent ? ws.lat : backbone_seg;
    MatMap norm = ws.h.view(seg.total, d), pooled = ws.small_in.view(B, d), hidden = ws.small_out.view(B, d);
    layer_norm(w_.pose_ln, f, norm);
    for (int b = 0; b < B; ++b) pooled.row(b) = norm.middleRows(seg.offset[b], seg.length[b]).colwise().mean();
    linear(w_.pose_decoder.fc1, pooled, hidden);
    gelu(hidden);
    linear(w_.pose_decoder.fc2, hidden, ws.goal_hat.view(B, config_.state_dim));
}

MatMap Model::sample(std::span<const Prepared> batch, Workspace& ws) const {
    Timed timed(ws.times, Part::expert);
    const int B = int(batch.size()), H = config_.horizon, A = config_.action_dim;
    MatMap a = ws.a.view(B * H, A);
    for (int b = 0; b < B; ++b) a.middleRows(b * H, H) = batch[b].noise;  // A_0 = eps
    set_uniform(ws.act, B, H);
    if (config_.coupling == Coupling::joint) {
        ws.joint_seg.clear();
        for (int b = 0; b < B; ++b) ws.joint_seg.add(ws.cond_seg.length[b] + H);
    }
    if (ws.probe) ws.probe->action_to_condition.assign(config_.n_layers, RowMat::Zero(H, ws.cond_seg.length[0]));
    // Euler from tau = 0 (noise) to tau = 1 (data): A <- A + v(A, tau_i) / N, tau_i = i / N
    for (int i = 0; i < config_.flow_steps; ++i) expert_step(i, ws);
    return a;
}

void Model::precompute_time_conditioning() {
    // time embedding t = SiLU(fc2(SiLU(fc1(sincos(tau))))), then each layer's adaLN row ada(t) and the final
    // one: the same products the steps ran before, once per model instead of once per step and batch
    const int d = config_.d_model, per_step = time_conditioning_width();
    time_conditioning_.resize(size_t(config_.flow_steps) * per_step);
    RowMat t_in(1, d), t_hidden(1, d), t(1, d);
    for (int i = 0; i < config_.flow_steps; ++i) {
        sincos_embedding(float(i) / float(config_.flow_steps), d, t_in.data());
        linear(w_.time_fc1, t_in, t_hidden);
        silu(t_hidden);
        linear(w_.time_fc2, t_hidden, t);
        silu(t);
        float* row = time_conditioning_.data() + size_t(i) * per_step;
        for (const ExpertLayer& E : w_.expert) linear(E.ada, t, MatMap(row, 1, E.ada.out)), row += E.ada.out;
        linear(w_.final_ada, t, MatMap(row, 1, w_.final_ada.out));
    }
}

int Model::time_conditioning_width() const {
    int width = w_.final_ada.out;
    for (const ExpertLayer& E : w_.expert) width += E.ada.out;
    return width;
}

void Model::expert_step(int step, Workspace& ws) const {
    const int d = config_.d_model, H = config_.horizon, A = config_.action_dim, B = ws.act.size(), BH = B * H;
    const int M = config_.mlp_ratio * d;
    const bool cross = config_.coupling == Coupling::cross;
    MatMap a = ws.a.view(BH, A);
    // the read-out averages this step's action -> C_l weights (the C_l columns of them) over the N steps
    RowMat* weights = ws.probe ? &ws.probe->step : nullptr;
    auto record = [&](int l) {
        if (weights) ws.probe->action_to_condition[l] += weights->leftCols(ws.cond_seg.length[0]) / float(config_.flow_steps);
    };

    // this step's adaLN rows, one for the whole batch (every request is at the same tau), computed at load
    const float* time_row = time_conditioning_.data() + size_t(step) * time_conditioning_width();

    // action tokens: a_tau W_in^T + b_in + E_act
    MatMap x = ws.x.view(BH, d), h = ws.h.view(BH, d), att = ws.att.view(BH, d), m = ws.mlp.view(BH, M);
    linear(w_.action_in, a, x);
    const ConstMatMap pos(w_.action_pos, H, d);
    for (int b = 0; b < B; ++b) x.middleRows(b * H, H) += pos;

    auto mlp_block = [&](const Mlp& mlp, const float* shift, const float* scale, const float* gate) {
        layer_norm({}, x, h);
        modulate(h, shift, scale);
        linear(mlp.fc1, h, m);
        gelu(m);
        linear(mlp.fc2, m, h);
        add_gated(x, h, gate);
    };

    for (int l = 0; l < config_.n_layers; ++l) {
        const ExpertLayer& E = w_.expert[l];
        const float* mod = time_row;  // ada(t): [shift_1, scale_1, gate_1, shift_2, ...], each d wide
        time_row += E.ada.out;
        const MatMap cond_kv = ws.cond_kv[l].view(ws.cond_seg.total, 2 * d);
        MatMap qkv = ws.qkv.view(BH, 3 * d);
        layer_norm({}, x, h);
        modulate(h, mod, mod + d);
        if (cross) {
            // x = x + gate_1 * SA(mod(LN(x)))
            linear(E.sa_qkv, h, qkv);
            attend(ws, qkv.leftCols(d), ws.act, qkv.middleCols(d, d), qkv.rightCols(d), ws.act, config_.n_heads, att);
            linear(E.sa_out, att, h);
            add_gated(x, h, mod + 2 * d);
            // x = x + gate_2 * CA(mod(LN(x)); C_l), keys/values of C_l precomputed in encode
            layer_norm({}, x, h);
            modulate(h, mod + 3 * d, mod + 4 * d);
            MatMap q = ws.qkv.view(BH, d);
            linear(E.ca.q, h, q);
            attend(ws, q, ws.act, cond_kv.leftCols(d), cond_kv.rightCols(d), ws.cond_seg, config_.n_heads, att, weights);
            record(l);
            linear(E.ca.out, att, h);
            add_gated(x, h, mod + 5 * d);
            mlp_block(E.mlp, mod + 6 * d, mod + 7 * d, mod + 8 * d);
        } else {
            // x = x + gate_1 * Attn(q = actions, k/v = [C_l; actions])
            linear(E.attn_qkv, h, qkv);
            MatMap joint = ws.joint_kv.view(ws.joint_seg.total, 2 * d);
            for (int b = 0; b < B; ++b) {
                const int nc = ws.cond_seg.length[b], off = ws.joint_seg.offset[b];
                joint.middleRows(off, nc) = cond_kv.middleRows(ws.cond_seg.offset[b], nc);
                joint.middleRows(off + nc, H) = qkv.block(b * H, d, H, 2 * d);
            }
            attend(ws, qkv.leftCols(d), ws.act, joint.leftCols(d), joint.rightCols(d), ws.joint_seg, config_.n_heads,
                      att, weights);
            record(l);  // keys [C_l; actions]: the C_l part
            linear(E.attn_out, att, h);
            add_gated(x, h, mod + 2 * d);
            mlp_block(E.mlp, mod + 3 * d, mod + 4 * d, mod + 5 * d);
        }
    }

    // v = out(mod(LN(x), shift_f, scale_f)); A <- A + v / N
    MatMap v = ws.velocity.view(BH, A);
    layer_norm({}, x, h);
    modulate(h, time_row, time_row + d);
    linear(w_.action_out, h, v);
    a += v / float(config_.flow_steps);
}

PartFlops Model::flops_per_part(int T) const {
    // counts 2 flops per multiply-add of every matrix product a request owns; the time embedding and adaLN
    // rows are shared by the whole batch and not counted, so the figure is conservative.
    const double d = config_.d_model, M = config_.mlp_ratio * d, S = config_.state_dim, A = config_.action_dim;
    const double H = config_.horizon, K = config_.n_latents, N = config_.flow_steps, L = config_.n_layers;
    const double V = config_.uses_images() ? config_.visual_tokens() : 0, n = T + 1 + V;
    auto mm = [](double rows, double in, double out) { return 2 * rows * in * out; };
    auto attn = [](double nq, double nk, double width) { return 4 * nq * nk * width; };  // scores + weighted sum
    PartFlops f;

    f[Part::stem] = mm(V, config_.token_in_dim(), d);
    if (V > 0 && config_.visual_stem == VisualStem::conv)
        for (int i = 0, in = 3, cells = config_.image_size * config_.image_size; i < config_.stem_layers();
             in = config_.stem_channels(i++))
            f[Part::stem] += config_.cameras.size() * mm(cells /= 4, 9.0 * in, config_.stem_channels(i));
    f[Part::backbone] = mm(1, S, d) + L * (mm(n, d, 3 * d) + mm(n, d, d) + mm(n, d, M) + mm(n, M, d));
    f[Part::attention] = L * attn(n, n, d);
    double C = 0;
    switch (config_.conditioning) {
        case Conditioning::baseline: C = n; break;
        case Conditioning::stage1: C = T + 1 + config_.n_goal_tokens; break;
        case Conditioning::language_state: C = T + 1; break;
        case Conditioning::lit: C = K; break;
        case Conditioning::lit_direct_visual: C = K + V; break;
    }
    double& interface = f[Part::interface];
    if (config_.uses_interface()) {
        auto ca = [&](double nk) { return mm(K, d, d) + mm(nk, d, 2 * d) + mm(K, d, d); };
        interface += L * (mm(K, d, 3 * d) + mm(K, d, d) + ca(T + 1) + ca(V));
        f[Part::attention] += L * (attn(K, K, d) + attn(K, T + 1, d) + attn(K, V, d));
    }
    if (config_.conditioning == Conditioning::stage1)
        interface += mm(1, S, d) + mm(1, d, d) + mm(1, d, config_.n_goal_tokens * d);
    if (config_.pose_decoder != PoseDecoder::none) interface += mm(1, d, d) + mm(1, d, S);
    interface += L * mm(C, d, 2 * d);  // keys/values of every C_l, once

    double step = mm(H, A, d) + mm(H, d, A) + L * (mm(H, d, M) + mm(H, M, d)), step_attention = 0;
    if (config_.coupling == Coupling::cross) {
        step += L * (mm(H, d, 3 * d) + mm(H, d, d) + mm(H, d, d) + mm(H, d, d));
        step_attention = L * (attn(H, H, d) + attn(H, C, d));
    } else {
        step += L * (mm(H, d, 3 * d) + mm(H, d, d));
        step_attention = L * attn(H, C + H, d);
    }
    f[Part::expert] = N * step;
    f[Part::attention] += N * step_attention;
    return f;
}

}  // namespace lit
