// forward.h - the batched LIT forward pass: encode (once per request) and sample (N expert steps).
#pragma once

#include "bf16.h"
#include "layers.h"
#include "weights.h"

#include <array>
#include <chrono>
#include <span>
#include <vector>

namespace lit {

// one request after preprocessing: everything in the model's (normalised) units.
struct Prepared {
    std::vector<int> tokens;   // T token ids
    std::vector<float> state;  // (S) normalised
    RowMat patches;            // (n_cam * P, patch_dim), cameras in config order; empty if image-free
    std::vector<float> goal;   // (S) normalised, stage1 only
    RowMat noise;              // (H, A) eps
};

// what the attention read-out (Policy::attention) keeps of one request's pass, heads averaged.
struct AttentionProbe {
    std::vector<RowMat> latent_to_visual;     // per layer l: (K, V), latent queries over H_l^vis
    std::vector<RowMat> action_to_condition;  // per layer l: (H, C_l rows), averaged over the N Euler steps
    RowMat step;                              // one attention call's weights
};

// the parts of a forward pass, as bench_engine's roofline reports them. attention is every part's attention
// (scores, softmax, weighted sum); each other part is its own products and element-wise work without it.
enum class Part { stem, backbone, interface, expert, attention, count };

// 2 x multiply-adds of one request's matrix products, per part.
struct PartFlops {
    std::array<double, size_t(Part::count)> flops{};
    double& operator[](Part p) { return flops[size_t(p)]; }
    double operator[](Part p) const { return flops[size_t(p)]; }
    double total() const;
};

// where a pass spends its time, per part, none counted twice: entering a part pauses the one it is inside. Wall
// time from the cheap clock (a thread's CPU clock is a system call, which cost the conv64 model 15% at batch 1):
// on a shared machine other processes' turns land in the parts in proportion to their time, so the roofline
// reads shares from it and scales them to the request's CPU time.
class PartTimes {
public:
    std::array<double, size_t(Part::count)> seconds{};
    // the part now running (count: none); returns the one it replaces
    Part enter(Part p);

private:
    Part current_ = Part::count;
    std::chrono::steady_clock::time_point since_;
};

// scratch and results of one batch; reused across batches so steady-state serving does not allocate.
struct Workspace {
    // backbone
    Segments seq, sem, vis;  // per request: all backbone rows, language+state rows, visual rows
    Buffer x, h, qkv, att, mlp, small_in, small_out;
    Buffer stem_in, stem_out, stem_cols;  // conv stem feature maps and im2col rows
    std::vector<Buffer> hidden;  // H_l (seq rows, d), l = 1..L
    std::vector<Buffer> h_sem, h_vis;  // gathered H_l^sem, H_l^vis
    // interface
    Segments lat;
    Buffer z, kv, goal_tokens;
    std::vector<Buffer> z_layers;  // Z_l (K rows per request, d)
    // conditioning
    Segments cond_seg;
    std::vector<Buffer> cond, cond_kv;  // C_l and its keys/values, per layer
    Buffer goal_hat;                    // (B, S) normalised, when the config has a pose decoder
    // expert
    Segments act, joint_seg;
    Buffer a, xa, ha, qkva, atta, mlpa, joint_kv, velocity;
    // set only by the read-out, for a batch of one; serving leaves it null
    AttentionProbe* probe = nullptr;
    // set only by bench_engine's roofline; serving leaves it null and reads no clock
    PartTimes* times = nullptr;
};

class Model {
public:
    // bf16: every product's weights converted once, here (bf16.h); throws Error where bf16 is unavailable
    Model(const ModelConfig& config, const Checkpoint& checkpoint, Precision precision = Precision::fp32);

    // backbone, interface, conditioning C_l and its keys/values, pose decoder: once per request.
    void encode(std::span<const Prepared> batch, Workspace& ws) const;
    // N Euler steps of the expert from the requests' noise; returns the normalised chunks (B*H, A).
    MatMap sample(std::span<const Prepared> batch, Workspace& ws) const;
    // the conditioning C_l (0-based layer) of the last encode, (cond rows, d), request b at ws.cond_seg.
    MatMap conditioning(Workspace& ws, int layer) const;

    const ModelConfig& config() const { return config_; }
    // 2 x multiply-adds of one request with T instruction tokens (matrix products only), in all and per part.
    double flops_per_request(int T) const { return flops_per_part(T).total(); }
    PartFlops flops_per_part(int T) const;

private:
    void backbone(std::span<const Prepared> batch, Workspace& ws) const;
    // what patch_embed reads, (B V, token_in_dim): patch rows, or the conv stem's last feature map
    MatMap visual_features(std::span<const Prepared> batch, Workspace& ws) const;
    void latent_interface(Workspace& ws) const;
    void build_conditioning(std::span<const Prepared> batch, Workspace& ws) const;
    void pose_decoder(Workspace& ws) const;
    // one Euler step i of N (tau = i / N)
    void expert_step(int step, Workspace& ws) const;
    // every Linear's weight packed in bf16 (bf16_weights_)
    void convert_to_bf16();
    // fills time_conditioning_: per step, each expert layer's adaLN row, then the final adaLN row
    void precompute_time_conditioning();
    int time_conditioning_width() const;  // floats per step

    ModelConfig config_;
    Weights w_;
    std::vector<PackedBf16Ptr> bf16_weights_;  // every Linear's weight packed in bf16, where the precision is bf16
    std::vector<float> time_conditioning_;  // (N, time_conditioning_width()): depends on the step alone
};

}  // namespace lit
