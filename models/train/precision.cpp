// precision.cpp - linear(): one autograd function whose three products run in bf16 through oneDNN.
#include "precision.h"

#include "lit/bf16.h"

namespace lit::train {

namespace {

using torch::Tensor;

thread_local bool bf16_products = false;

const uint16_t* bits(const Tensor& t) { return reinterpret_cast<const uint16_t*>(t.data_ptr<at::BFloat16>()); }

// a (m, k) @ b -> (m, n) fp32; a, b contiguous bf16, b (k, n) or, with b_rows_are_columns, (n, k)
Tensor product(const Tensor& a, const Tensor& b, bool b_rows_are_columns, const Tensor& bias = Tensor()) {
    const int64_t m = a.size(0), k = a.size(1), n = b_rows_are_columns ? b.size(0) : b.size(1);
    Tensor c = torch::empty({m, n}, a.options().dtype(torch::kFloat32));
    matmul_bf16(bits(a), bits(b), b_rows_are_columns, bias.defined() ? bias.data_ptr<float>() : nullptr,
                c.data_ptr<float>(), m, k, n, n);
    return c;
}

struct Bf16Linear : torch::autograd::Function<Bf16Linear> {
    // x (n, in) fp32 contiguous, W (out, in), b (out) or empty -> (n, out); x and W are kept in bf16 for the
    // backward, half the memory of fp32 copies
    static Tensor forward(torch::autograd::AutogradContext* ctx, const Tensor& x, const Tensor& weight, const Tensor& bias) {
        const Tensor xb = x.to(torch::kBFloat16), wb = weight.to(torch::kBFloat16).contiguous();
        ctx->save_for_backward({xb, wb});
        ctx->saved_data["bias"] = bias.numel() > 0;
        return product(xb, wb, true, bias.numel() ? bias.contiguous() : Tensor());  // x W^T + b
    }

    static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                   torch::autograd::variable_list grads) {
        const auto saved = ctx->get_saved_variables();
        const Tensor& xb = saved[0];
        const Tensor& wb = saved[1];
        const Tensor& gy = grads[0];
        const Tensor gyb = gy.contiguous().to(torch::kBFloat16);
        // only what autograd asks for: a frozen layer needs dx alone, the first layer on data dW alone
        const Tensor gx = ctx->needs_input_grad(0) ? product(gyb, wb, false) : Tensor();  // dy (n, out) @ W (out, in)
        const Tensor gw = ctx->needs_input_grad(1) ? product(gyb.t().contiguous(), xb, false) : Tensor();  // dy^T @ x
        const Tensor gb = ctx->saved_data["bias"].toBool() ? gy.sum(0) : Tensor();  // summed in fp32
        return {gx, gw, gb};
    }
};

}  // namespace

Bf16Products::Bf16Products(bool enabled) : previous_(bf16_products) { bf16_products = enabled; }
Bf16Products::~Bf16Products() { bf16_products = previous_; }

Tensor linear(const torch::nn::Linear& l, const Tensor& x) {
    if (!bf16_products || !x.device().is_cpu() || x.scalar_type() != torch::kFloat32) return l.ptr()->forward(x);
    const int64_t in = x.size(-1);
    std::vector<int64_t> shape = x.sizes().vec();
    shape.back() = l->weight.size(0);
    const Tensor bias = l->bias.defined() ? l->bias : torch::empty({0}, x.options());  // autograd takes no undefined input
    return Bf16Linear::apply(x.reshape({-1, in}).contiguous(), l->weight, bias).view(shape);
}

}  // namespace lit::train
