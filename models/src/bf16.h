// bf16.h - the engine's layer products in bf16 (`precision: bf16`; docs/performance.md, "The bf16 lever"):
// weights are converted once, at load, activations rounded to bf16 on every product (lit/bf16.h).
#pragma once

#include "layers.h"
#include "lit/bf16.h"

namespace lit {

// x (n, in) @ W^T (in, out) + b -> y (n, out); W bf16 (out, in) as Linear::weight_bf16, b fp32.
void linear_bf16(const Linear& l, const ConstMatRef& x, MatRef y);

}  // namespace lit
