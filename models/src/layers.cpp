// layers.cpp - numeric kernels. The large products go to Eigen's GEMM (oneDNN in bf16), attention to its own kernel; the
// rest are plain row loops.
#include "layers.h"

#include "bf16.h"

#include "lit/error.h"

#include <unsupported/Eigen/SpecialFunctions>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace lit {

// rows per parallel chunk of the element-wise kernels: below this a thread team costs more than it saves.
constexpr Eigen::Index parallel_rows = 64;

void linear(const Linear& l, const ConstMatRef& x, MatRef y) {
    if (l.bf16) return linear_bf16(l, x, y);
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

namespace {

constexpr int query_block = 8;  // query rows computed together: each key and value row loaded serves all of them
constexpr int lanes = 16;       // key counts padded to a multiple of one vector

// 16 floats: one AVX-512 register (or two, four narrower ones); GCC/Clang vector extensions, so the kernel below
// is vectorised as written instead of as the auto-vectoriser guesses
typedef float vec16 __attribute__((vector_size(64)));
inline vec16 load(const float* p) {
    vec16 v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
inline void store(float* p, vec16 v) { std::memcpy(p, &v, sizeof v); }

using AlignedFloats = std::vector<float, Eigen::aligned_allocator<float>>;

// one (request, head): out (nq, hd) = softmax(q k^T scale) v, every operand a row-strided view (its leading
// dimension ld). The keys are copied once, transposed and scaled, so a block of query rows scores a vector of keys
// at a time; the softmax exponentiates whole padded vectors. HV: hd / 16 where hd is a multiple of 16, so a
// block's outputs stay in registers (0: any hd, scalar sums). weights, when given, accumulates p / n_heads.
template <int HV>
void attend_head(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv, float* out,
                 int64_t ldo, int nq, int nk, int hd, float scale, float head_share, RowMat* weights,
                 AlignedFloats& kt, AlignedFloats& p) {
    if (nk == 0) {  // nothing to attend to: a zero output, as an empty weighted sum
        for (int i = 0; i < nq; ++i) std::fill_n(out + int64_t(i) * ldo, hd, 0.0f);
        return;
    }
    const int nkp = (nk + lanes - 1) / lanes * lanes;
    kt.assign(size_t(hd) * nkp, 0.0f);  // (hd, nkp): kt[j][c] = k[c][j] scale, zero past nk
    for (int c = 0; c < nk; ++c)
        for (int j = 0; j < hd; ++j) kt[size_t(j) * nkp + c] = k[c * ldk + j] * scale;
    p.resize(size_t(query_block) * nkp);
    for (int i0 = 0; i0 < nq; i0 += query_block) {
        const int rows = std::min(query_block, nq - i0);
        const float* qr[query_block];  // past the last query, repeat it: the block's size stays fixed, those rows are dropped
        for (int r = 0; r < query_block; ++r) qr[r] = q + int64_t(i0 + std::min(r, rows - 1)) * ldq;
        // scores (query_block, nkp)
        for (int c0 = 0; c0 < nkp; c0 += lanes) {
            vec16 acc[query_block] = {};
            for (int j = 0; j < hd; ++j) {
                const vec16 kj = load(kt.data() + size_t(j) * nkp + c0);
                for (int r = 0; r < query_block; ++r) acc[r] += qr[r][j] * kj;
            }
            for (int r = 0; r < query_block; ++r) store(p.data() + size_t(r) * nkp + c0, acc[r]);
        }
        // softmax of each row over its nk keys (the padding is exponentiated and never read)
        float inv_sum[query_block];
        for (int r = 0; r < query_block; ++r) {
            Eigen::Map<Eigen::ArrayXf, Eigen::AlignedMax> row(p.data() + size_t(r) * nkp, nkp);
            row = (row - row.head(nk).maxCoeff()).exp();
            inv_sum[r] = 1.0f / row.head(nk).sum();
        }
        // out rows = p v / sum
        if constexpr (HV > 0) {
            vec16 o[query_block][HV] = {};
            for (int c = 0; c < nk; ++c) {
                vec16 vc[HV];
                for (int t = 0; t < HV; ++t) vc[t] = load(v + int64_t(c) * ldv + t * lanes);
                for (int r = 0; r < query_block; ++r) {
                    const float w = p[size_t(r) * nkp + c];
                    for (int t = 0; t < HV; ++t) o[r][t] += w * vc[t];
                }
            }
            for (int r = 0; r < rows; ++r)
                for (int t = 0; t < HV; ++t) store(out + int64_t(i0 + r) * ldo + t * lanes, o[r][t] * inv_sum[r]);
        } else {
            for (int r = 0; r < rows; ++r) {
                float* dst = out + int64_t(i0 + r) * ldo;
                std::fill_n(dst, hd, 0.0f);
                for (int c = 0; c < nk; ++c)
                    for (int t = 0; t < hd; ++t) dst[t] += p[size_t(r) * nkp + c] * v[int64_t(c) * ldv + t];
                for (int t = 0; t < hd; ++t) dst[t] *= inv_sum[r];
            }
        }
        if (weights) {
#pragma omp critical(lit_attention_weights)
            for (int r = 0; r < rows; ++r)
                for (int c = 0; c < nk; ++c) (*weights)(i0 + r, c) += p[size_t(r) * nkp + c] * inv_sum[r] * head_share;
        }
    }
}

}  // namespace

void attention(const ConstMatRef& q, const Segments& q_seg, const ConstMatRef& k, const ConstMatRef& v,
               const Segments& kv_seg, int n_heads, MatRef out, RowMat* weights) {
    const int hd = int(q.cols()) / n_heads;
    if (weights) {
        if (q_seg.size() != 1) throw Error("attention weights are read for one request at a time");
        weights->setZero(q_seg.length[0], kv_seg.length[0]);
    }
    const float scale = 1.0f / std::sqrt(float(hd)), head_share = 1.0f / float(n_heads);
    const auto head = hd == 16 ? attend_head<1> : hd == 32 ? attend_head<2> : hd == 64 ? attend_head<4> : attend_head<0>;
    const int jobs = q_seg.size() * n_heads;
    // one job per (request, head); each job writes its own block of out, so jobs run in parallel.
#pragma omp parallel
    {
        std::vector<float, Eigen::aligned_allocator<float>> kt, p;
#pragma omp for schedule(static)
        for (int job = 0; job < jobs; ++job) {
            const int b = job / n_heads, h = job % n_heads;
            const int64_t qo = q_seg.offset[b], ko = kv_seg.offset[b];
            head(q.data() + qo * q.outerStride() + h * hd, q.outerStride(), k.data() + ko * k.outerStride() + h * hd,
                 k.outerStride(), v.data() + ko * v.outerStride() + h * hd, v.outerStride(),
                 out.data() + qo * out.outerStride() + h * hd, out.outerStride(), q_seg.length[b], kv_seg.length[b], hd,
                 scale, head_share, weights, kt, p);
        }
    }
}

}  // namespace lit
