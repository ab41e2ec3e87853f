// layers.cpp - numeric kernels. The large products go to Eigen's GEMM; the rest are plain row loops.
#include "layers.h"

#include "bf16.h"

#include "lit/error.h"

#include <unsupported/Eigen/SpecialFunctions>

#include <algorithm>
#include <cmath>

namespace lit {

// rows per parallel chunk of the element-wise kernels: below this a thread team costs more than it saves.
constexpr Eigen::Index parallel_rows = 64;

void linear(const Linear& l, const ConstMatRef& x, MatRef y) {
    if (l.weight_bf16) return linear_bf16(l, x, y);
    // bias first, then accumulate: Eigen's "+=" product skips the zero fill that "=" does
    y.rowwise() = Eigen::Map<const RowVec>(l.bias, l.out);
    y.noalias() += x * ConstMatMap(l.weight, l.out, l.in).transpose();
}

void conv3x3_s2(const Linear& conv, const ConstMatRef& x, int n, int h, int w, MatRef cols, MatRef y) {
    const int c_in = int(x.cols()), ho = h / 2, wo = w / 2;
    // im2col: column (ci, ky, kx) -> ci * 9 + ky * 3 + kx, torch's kernel order; zero outside the image
#pragma omp parallel for schedule(static) if (n * ho >= 2 * parallel_rows)
    for (int r = 0; r < n * ho; ++r) {
        const int img = r / ho, oy = r % ho;
        for (int ox = 0; ox < wo; ++ox) {
            float* col = cols.row((img * ho + oy) * wo + ox).data();
            for (int ky = 0; ky < 3; ++ky)
                for (int kx = 0; kx < 3; ++kx) {
                    const int iy = 2 * oy - 1 + ky, ix = 2 * ox - 1 + kx;
                    const bool inside = iy >= 0 && iy < h && ix >= 0 && ix < w;
                    const float* src = inside ? x.row((img * h + iy) * w + ix).data() : nullptr;
                    for (int ci = 0; ci < c_in; ++ci) col[ci * 9 + ky * 3 + kx] = inside ? src[ci] : 0.0f;
                }
        }
    }
    linear(conv, cols, y);
}

void layer_norm(const Norm& norm, const ConstMatRef& x, MatRef y) {
    const Eigen::Index d = x.cols();
#pragma omp parallel for schedule(static) if (x.rows() >= 2 * parallel_rows)
    for (Eigen::Index r = 0; r < x.rows(); ++r) {
        const auto row = x.row(r);
        const float mean = row.mean();
        const float var = (row.array() - mean).square().mean();
        const float inv = 1.0f / std::sqrt(var + 1e-5f);
        auto out = y.row(r);
        out = (row.array() - mean) * inv;
        if (norm.weight) {
            out.array() *= Eigen::Map<const RowVec>(norm.weight, d).array();
            out.array() += Eigen::Map<const RowVec>(norm.bias, d).array();
        }
    }
}

void group_norm(const Norm& norm, int groups, int n, MatRef x) {
    const Eigen::Index cells = x.rows() / n, C = x.cols(), per = C / groups;
#pragma omp parallel for schedule(static) collapse(2) if (x.rows() >= 2 * parallel_rows)
    for (int img = 0; img < n; ++img)
        for (int g = 0; g < groups; ++g) {
            auto block = x.block(img * cells, g * per, cells, per);
            // in double: an image's group sums up to 64x64 x C / groups values
            const double mean = block.cast<double>().mean();
            const double var = (block.cast<double>().array() - mean).square().mean();
            const float inv = float(1.0 / std::sqrt(var + 1e-5));
            block.array() = (block.array() - float(mean)) * inv;
            block.array().rowwise() *= Eigen::Map<const RowVec>(norm.weight + g * per, per).array();
            block.array().rowwise() += Eigen::Map<const RowVec>(norm.bias + g * per, per).array();
        }
}

void modulate(MatRef y, const float* shift, const float* scale) {
    const Eigen::Index d = y.cols();
    const RowVec one_plus_scale = Eigen::Map<const RowVec>(scale, d).array() + 1.0f;
    y.array().rowwise() *= one_plus_scale.array();
    y.rowwise() += Eigen::Map<const RowVec>(shift, d);
}

void add_gated(MatRef x, const ConstMatRef& y, const float* gate) {
    x.array() += y.array().rowwise() * Eigen::Map<const RowVec>(gate, x.cols()).array();
}

void gelu(MatRef x) {
    // Eigen's vectorised erf: the exact GELU without a scalar libm call per element; row chunks in parallel
    const Eigen::Index chunks = (x.rows() + parallel_rows - 1) / parallel_rows;
#pragma omp parallel for schedule(static) if (chunks > 1)
    for (Eigen::Index c = 0; c < chunks; ++c) {
        auto block = x.middleRows(c * parallel_rows, std::min(parallel_rows, x.rows() - c * parallel_rows)).array();
        block = 0.5f * block * (1.0f + (block * float(M_SQRT1_2)).erf());
    }
}

void silu(MatRef x) { x.array() = x.array() / (1.0f + (-x.array()).exp()); }

void softmax_rows(MatRef s) {
    for (Eigen::Index r = 0; r < s.rows(); ++r) {
        auto row = s.row(r);
        row.array() = (row.array() - row.maxCoeff()).exp();
        row /= row.sum();
    }
}

void sincos_embedding(float tau, int dim, float* out) {
    const int half = dim / 2;
    const double min_period = 4e-3, max_period = 4.0;
    for (int i = 0; i < half; ++i) {
        const double fraction = half > 1 ? double(i) / (half - 1) : 0.0;
        const double period = min_period * std::pow(max_period / min_period, fraction);
        const double arg = 2.0 * M_PI * double(tau) / period;
        out[i] = float(std::sin(arg));
        out[half + i] = float(std::cos(arg));
    }
}

void attention(const ConstMatRef& q, const Segments& q_seg, const ConstMatRef& k, const ConstMatRef& v,
               const Segments& kv_seg, int n_heads, MatRef out, RowMat* weights) {
    const int hd = int(q.cols()) / n_heads;
    if (weights) {
        if (q_seg.size() != 1) throw Error("attention weights are read for one request at a time");
        weights->setZero(q_seg.length[0], kv_seg.length[0]);
    }
    const float scale = 1.0f / std::sqrt(float(hd));
    const int jobs = q_seg.size() * n_heads;
    // one job per (request, head); each job writes its own block of out, so jobs run in parallel.
#pragma omp parallel
    {
        RowMat scores;
#pragma omp for schedule(static)
        for (int job = 0; job < jobs; ++job) {
            const int b = job / n_heads, h = job % n_heads;
            const auto qh = q.block(q_seg.offset[b], h * hd, q_seg.length[b], hd);
            const auto kh = k.block(kv_seg.offset[b], h * hd, kv_seg.length[b], hd);
            const auto vh = v.block(kv_seg.offset[b], h * hd, kv_seg.length[b], hd);
            scores.resize(q_seg.length[b], kv_seg.length[b]);
            scores.noalias() = (qh * kh.transpose()) * scale;  // (nq, hd) @ (hd, nk) -> (nq, nk)
            softmax_rows(scores);
            if (weights) {
#pragma omp critical(lit_attention_weights)
                *weights += scores / float(n_heads);
            }
            out.block(q_seg.offset[b], h * hd, q_seg.length[b], hd).noalias() = scores * vh;  // (nq, nk) @ (nk, hd)
        }
    }
}

}  // namespace lit
