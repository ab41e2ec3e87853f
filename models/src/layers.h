// layers.h - the few numeric kernels of the forward pass. Rows are tokens; every matrix is row-major.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace lit {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowVec = Eigen::Matrix<float, 1, Eigen::Dynamic>;
using MatRef = Eigen::Ref<RowMat>;
using ConstMatRef = Eigen::Ref<const RowMat>;
using MatMap = Eigen::Map<RowMat>;
using ConstMatMap = Eigen::Map<const RowMat>;

struct PackedBf16;  // a weight in bf16, in the layout oneDNN's product reads (bf16.h)

// weights point into the memory-mapped checkpoint.
struct Linear {
    const float* weight = nullptr;  // (out, in)
    const float* bias = nullptr;    // (out)
    int out = 0, in = 0;
    const PackedBf16* bf16 = nullptr;  // the weight packed in bf16 where the model runs in bf16 (bf16.h); else null
};
struct Norm {
    const float* weight = nullptr;  // (dim)
    const float* bias = nullptr;    // (dim)
    int dim = 0;
};

// a growable scratch matrix: its memory is reused across batches and only ever grows.
class Buffer {
public:
    MatMap view(Eigen::Index rows, Eigen::Index cols) {
        if (data_.size() < size_t(rows * cols)) data_.resize(size_t(rows * cols));
        return MatMap(data_.data(), rows, cols);
    }

private:
    // aligned like Eigen's own storage, so every workspace rounds identically (reductions peel by alignment)
    std::vector<float, Eigen::aligned_allocator<float>> data_;
};

// where each request's rows sit in a stacked matrix.
struct Segments {
    std::vector<int> offset, length;
    int total = 0;
    void clear() { offset.clear(), length.clear(), total = 0; }
    void add(int n) { offset.push_back(total), length.push_back(n), total += n; }
    int size() const { return int(offset.size()); }
};

// x (n, in) @ W^T (in, out) + b -> y (n, out); in bf16 (bf16.h) where l has bf16 weights
void linear(const Linear& l, const ConstMatRef& x, MatRef y);
// y = (x - mean) / sqrt(var + 1e-5) * w + b, per row; norm.weight == nullptr means no affine part
void layer_norm(const Norm& norm, const ConstMatRef& x, MatRef y);
// GroupNorm of n images in place: x (n cells, C) rows, image by image; each of `groups` runs of C / groups
// channels is normalised over its cells x channels (eps 1e-5, as LibTorch's), then the per-channel affine
void group_norm(const Norm& norm, int groups, int n, MatRef x);
// y = y * (1 + scale) + shift, the same (d) shift and scale for every row (adaLN)
void modulate(MatRef y, const float* shift, const float* scale);
// x = x + gate * y, gate (d) broadcast over rows (adaLN-Zero's gated residual)
void add_gated(MatRef x, const ConstMatRef& y, const float* gate);
// exact erf GELU, in place
void gelu(MatRef x);
// x * sigmoid(x), in place
void silu(MatRef x);
// softmax of each row, in place
void softmax_rows(MatRef s);
// openpi's posemb_sincos: tau -> (dim) [sin(2 pi tau / p_i); cos(2 pi tau / p_i)], periods 4e-3..4
void sincos_embedding(float tau, int dim, float* out);

// 3x3 convolution, stride 2, padding 1, over n stacked HWC images:
// x (n h w, c_in) -> y (n (h/2) (w/2), c_out), rows row-major per image; conv.weight is torch's
// (c_out, c_in, 3, 3) read as (c_out, 9 c_in); cols is scratch (n (h/2) (w/2), 9 c_in) for the im2col rows.
void conv3x3_s2(const Linear& conv, const ConstMatRef& x, int n, int h, int w, MatRef cols, MatRef y);

// multi-head attention of every request's queries over that request's keys and values:
// for request b, q rows q_seg[b], k/v rows kv_seg[b]; out (q rows, d) = softmax(q k^T / sqrt(hd)) v per head.
// weights, when given (one request only; the attention read-out), receives the softmax averaged over heads,
// (q rows, kv rows); serving passes none and pays nothing for it.
void attention(const ConstMatRef& q, const Segments& q_seg, const ConstMatRef& k, const ConstMatRef& v,
               const Segments& kv_seg, int n_heads, MatRef out, RowMat* weights = nullptr);

}  // namespace lit
