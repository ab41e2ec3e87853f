// attention.h - multi-head scaled dot-product attention for the trainer, with its own CPU backward.
//
// Debian's LibTorch 1.13 (OpenBLAS, no MKL) runs a CPU bmm as one tiny GEMM per batch item, each behind a
// select(): the policy's attention is (B heads) products of 8-50 rows by 16 columns, and those loops were 73% of
// a Stage-2 step (docs/performance.md, "Training"). attend() on CPU is therefore one autograd function whose
// forward and backward loop over (batch, head) with Eigen products on views of the contiguous inputs; it is the
// same mathematics as attend_reference() (which CUDA tensors use), checked against it in test_train.
#pragma once

#include <torch/torch.h>

namespace lit::train {

// softmax(q k^T / sqrt(d / n_heads) + key_bias) v per head. q (B, nq, d), k and v (B, nk, d); key_bias undefined
// or (B, 1, 1, nk), 0 at real keys and -inf at padded ones (every row keeps at least one real key). -> (B, nq, d)
torch::Tensor attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                     const torch::Tensor& key_bias, int n_heads);

// the same through LibTorch's own ops (matmul, softmax), differentiated by autograd.
torch::Tensor attend_reference(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                               const torch::Tensor& key_bias, int n_heads);

}  // namespace lit::train
