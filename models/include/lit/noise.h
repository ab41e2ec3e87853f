// noise.h - the reproducible Gaussian noise of docs/model.md (SplitMix64 + Box-Muller).
#pragma once

#include <cstddef>
#include <cstdint>

namespace lit {

// fills out[0..n) with N(0, 1) samples determined by seed alone.
void gaussian_noise(uint64_t seed, float* out, size_t n);

}  // namespace lit
