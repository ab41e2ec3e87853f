// precision.h - the trainer's layer products in bf16 (`precision: bf16`, docs/training.md, "bf16 products").
//
// Mixed precision as CPU autocast does it, for the products only: the master weights, the optimiser, layer norms,
// softmax, GELU, the attention (attention.h) and the convolutional stem stay fp32; each Linear's forward and its
// two backward products (dx = dy W, dW = dy^T x) round their operands to bf16 and accumulate in fp32 through
// oneDNN (lit/bf16.h). LibTorch's own bf16 products would need its oneDNN switched on, and that switch also
// routes the convolution's backward through oneDNN, which was wrong on the project's Intel hosts (trainer.cpp).
#pragma once

#include <torch/torch.h>

namespace lit::train {

// while one lives, linear() on this thread runs its CPU products in bf16 (scoped like autocast's guard)
class Bf16Products {
public:
    explicit Bf16Products(bool enabled);
    ~Bf16Products();
    Bf16Products(const Bf16Products&) = delete;
    Bf16Products& operator=(const Bf16Products&) = delete;

private:
    bool previous_;
};

// l(x): x (..., in) -> (..., out); in bf16 under Bf16Products for CPU float tensors, else LibTorch's own
torch::Tensor linear(const torch::nn::Linear& l, const torch::Tensor& x);

}  // namespace lit::train
