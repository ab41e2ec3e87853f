// bf16.h - the engine's products in bf16 through oneDNN (`precision: bf16`; docs/performance.md, "The bf16
// lever"): AVX512_BF16 multiplies twice as many pairs per cycle as fp32 FMA. Weights are converted once, at
// load; activations are rounded to bf16 on every product; products accumulate and are written in fp32, so only
// the operands lose precision (8 bits of mantissa instead of 24).
#pragma once

#include "layers.h"

#include <cstdint>
#include <string>
#include <vector>

namespace lit {

// empty when this build and CPU run bf16 products; else why not (no oneDNN in the build, no bf16 kernel for
// this CPU), for the error that refuses `precision: bf16`.
std::string bf16_unavailable();

// round to nearest, ties to even: fp32 (n) -> bf16 bits (n)
void to_bf16(const float* x, uint16_t* out, size_t n);
float from_bf16(uint16_t b);

// x (n, in) @ W^T (in, out) + b -> y (n, out); W bf16 (out, in) as Linear::weight_bf16, b fp32.
void linear_bf16(const Linear& l, const ConstMatRef& x, MatRef y);

}  // namespace lit
