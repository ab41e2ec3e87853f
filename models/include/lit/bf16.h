// lit/bf16.h - matrix products with bf16 operands through oneDNN, shared by the engine (`precision: bf16`) and
// the trainer (`precision: bf16`, docs/training.md). AVX512_BF16 multiplies twice as many pairs per cycle as
// fp32 FMA; products accumulate and are written in fp32, so only the operands lose precision (8 bits of
// mantissa instead of 24).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace lit {

// empty when this build and CPU run bf16 products; else why not (no oneDNN in the build, no bf16 kernel for
// this CPU), for the error that refuses `precision: bf16`.
std::string bf16_unavailable();

// round to nearest, ties to even: fp32 (n) -> bf16 bits (n)
void to_bf16(const float* x, uint16_t* out, size_t n);
float from_bf16(uint16_t b);

// A (m, k) @ B (k, n) [+ bias (n)] -> C (m, n) fp32, row stride ldc. A is bf16, dense row-major; B is bf16,
// dense row-major (k, n), or with b_rows_are_columns the rows of an (n, k) matrix (a layer's W for x W^T).
// bias is fp32 or null. Throws lit::Error where bf16_unavailable() is not empty. Thread-safe.
void matmul_bf16(const uint16_t* a, const uint16_t* b, bool b_rows_are_columns, const float* bias, float* c,
                 int64_t m, int64_t k, int64_t n, int64_t ldc);

}  // namespace lit
