// attention.cpp - attend(): one autograd function on CPU (Eigen per batch item and head), LibTorch ops elsewhere.
#include "attention.h"

#include <ATen/Parallel.h>
#include <Eigen/Core>

#include <cmath>

namespace lit::train {

namespace {

using torch::Tensor;
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using HeadView = Eigen::Map<const RowMat, 0, Eigen::OuterStride<>>;
using HeadOut = Eigen::Map<RowMat, 0, Eigen::OuterStride<>>;

struct Shape {
    int64_t B, nq, nk, d, heads, hd;
    float scale;
};

Shape shape_of(const Tensor& q, const Tensor& k, int64_t heads) {
    const int64_t d = q.size(2);
    return {q.size(0), q.size(1), k.size(1), d, heads, d / heads, float(1.0 / std::sqrt(double(d / heads)))};
}

// head h's columns of batch item b in a (B, n, d) tensor: n rows of hd floats, d apart
HeadView head(const float* x, const Shape& s, int64_t n, int64_t b, int64_t h) {
    return HeadView(x + b * n * s.d + h * s.hd, n, s.hd, Eigen::OuterStride<>(s.d));
}
HeadOut head(float* x, const Shape& s, int64_t n, int64_t b, int64_t h) {
    return HeadOut(x + b * n * s.d + h * s.hd, n, s.hd, Eigen::OuterStride<>(s.d));
}

// runs f(b, h) for every (batch item, head) on the intra-op threads; items write disjoint blocks
template <class F>
void each_head(const Shape& s, F f) {
    const int64_t items = s.B * s.heads;
    const int64_t grain = std::max<int64_t>(1, 32768 / std::max<int64_t>(1, s.nq * s.nk * s.hd));
    at::parallel_for(0, items, grain, [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) f(i / s.heads, i % s.heads);
    });
}

struct AttentionFunction : torch::autograd::Function<AttentionFunction> {
    // q (B, nq, d), k v (B, nk, d) contiguous float; bias (B, nk), or empty for none (autograd takes no undefined
    // input) -> (B, nq, d)
    static Tensor forward(torch::autograd::AutogradContext* ctx, const Tensor& q, const Tensor& k, const Tensor& v,
                          const Tensor& bias, int64_t heads) {
        const Shape s = shape_of(q, k, heads);
        Tensor out = torch::empty_like(q);
        Tensor probs = torch::empty({s.B, s.heads, s.nq, s.nk}, q.options());  // P, kept for the backward
        const float *Q = q.data_ptr<float>(), *K = k.data_ptr<float>(), *V = v.data_ptr<float>();
        const float* bias_rows = bias.numel() ? bias.data_ptr<float>() : nullptr;
        float *O = out.data_ptr<float>(), *P_all = probs.data_ptr<float>();
        each_head(s, [&](int64_t b, int64_t h) {
            const HeadView Qh = head(Q, s, s.nq, b, h);
            const HeadView Kh = head(K, s, s.nk, b, h);
            const HeadView Vh = head(V, s, s.nk, b, h);
            Eigen::Map<RowMat> P(P_all + (b * s.heads + h) * s.nq * s.nk, s.nq, s.nk);
            P.noalias() = Qh * Kh.transpose();  // S (nq, nk)
            P *= s.scale;
            if (bias_rows) P.rowwise() += Eigen::Map<const Eigen::RowVectorXf>(bias_rows + b * s.nk, s.nk);
            for (int64_t r = 0; r < s.nq; ++r) {  // softmax per row; -inf keys become 0
                auto row = P.row(r).array();
                row = (row - row.maxCoeff()).exp();
                row /= row.sum();
            }
            head(O, s, s.nq, b, h).noalias() = P * Vh;
        });
        ctx->save_for_backward({q, k, v, probs});
        ctx->saved_data["heads"] = heads;
        return out;
    }

    // dV = P^T dO, dP = dO V^T, dS = P * (dP - rowsum(dP * P)), dQ = dS K scale, dK = dS^T Q scale
    static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                   torch::autograd::variable_list grads) {
        const auto saved = ctx->get_saved_variables();
        const Tensor &q = saved[0], &k = saved[1], &v = saved[2], &probs = saved[3];
        const Shape s = shape_of(q, k, ctx->saved_data["heads"].toInt());
        const Tensor grad_out = grads[0].contiguous();
        Tensor dq = torch::empty_like(q), dk = torch::empty_like(k), dv = torch::empty_like(v);
        const float *Q = q.data_ptr<float>(), *K = k.data_ptr<float>(), *V = v.data_ptr<float>();
        const float *dO = grad_out.data_ptr<float>(), *P_all = probs.data_ptr<float>();
        float *dQ = dq.data_ptr<float>(), *dK = dk.data_ptr<float>(), *dV = dv.data_ptr<float>();
        each_head(s, [&](int64_t b, int64_t h) {
            const HeadView Qh = head(Q, s, s.nq, b, h);
            const HeadView Kh = head(K, s, s.nk, b, h);
            const HeadView Vh = head(V, s, s.nk, b, h);
            const HeadView dOh = head(dO, s, s.nq, b, h);
            const Eigen::Map<const RowMat> P(P_all + (b * s.heads + h) * s.nq * s.nk, s.nq, s.nk);
            head(dV, s, s.nk, b, h).noalias() = P.transpose() * dOh;
            RowMat dS = dOh * Vh.transpose();  // dP (nq, nk)
            const Eigen::VectorXf dot = (dS.array() * P.array()).rowwise().sum();
            dS = (P.array() * (dS.array().colwise() - dot.array())).matrix() * s.scale;
            head(dQ, s, s.nq, b, h).noalias() = dS * Kh;
            head(dK, s, s.nk, b, h).noalias() = dS.transpose() * Qh;
        });
        return {dq, dk, dv, Tensor(), Tensor()};
    }
};

}  // namespace

Tensor attend_reference(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& key_bias, int n_heads) {
    const int64_t B = q.size(0), nq = q.size(1), nk = k.size(1), d = q.size(2), hd = d / n_heads;
    const Tensor qh = q.reshape({B, nq, n_heads, hd}).transpose(1, 2);
    const Tensor kh = k.reshape({B, nk, n_heads, hd}).transpose(1, 2);
    const Tensor vh = v.reshape({B, nk, n_heads, hd}).transpose(1, 2);
    Tensor s = torch::matmul(qh, kh.transpose(-2, -1)) * (1.0 / std::sqrt(double(hd)));
    if (key_bias.defined()) s = s + key_bias;
    return torch::matmul(torch::softmax(s, -1), vh).transpose(1, 2).reshape({B, nq, d});
}

Tensor attend(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& key_bias, int n_heads) {
    const bool bias_per_item = !key_bias.defined() || key_bias.sizes() == torch::IntArrayRef{q.size(0), 1, 1, k.size(1)};
    if (!q.is_cpu() || q.scalar_type() != torch::kFloat32 || !bias_per_item) return attend_reference(q, k, v, key_bias, n_heads);
    const Tensor bias = key_bias.defined() ? key_bias.reshape({q.size(0), k.size(1)}).contiguous() : torch::empty({0}, q.options());
    return AttentionFunction::apply(q.contiguous(), k.contiguous(), v.contiguous(), bias, int64_t(n_heads));
}

}  // namespace lit::train
