// noise.cpp - SplitMix64 uniforms turned into normals by Box-Muller, identical on every platform.
#include "lit/noise.h"

#include <cmath>

namespace lit {

namespace {
uint64_t splitmix64(uint64_t& state) {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
// 24 random bits -> [0, 1), exact in float
double uniform(uint64_t& state) { return double(splitmix64(state) >> 40) * 0x1.0p-24; }
}  // namespace

void gaussian_noise(uint64_t seed, float* out, size_t n) {
    uint64_t state = seed;
    for (size_t i = 0; i < n; i += 2) {
        const double u1 = uniform(state), u2 = uniform(state);
        const double r = std::sqrt(-2.0 * std::log(1.0 - u1));  // 1 - u1 in (0, 1]
        out[i] = float(r * std::cos(2.0 * M_PI * u2));
        if (i + 1 < n) out[i + 1] = float(r * std::sin(2.0 * M_PI * u2));
    }
}

}  // namespace lit
