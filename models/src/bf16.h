// bf16.h - the engine's layer products in bf16 (`precision: bf16`; docs/performance.md, "The bf16 lever"):
// weights are converted and packed once, at load, activations rounded to bf16 on every product (lit/bf16.h).
#pragma once

#include "layers.h"
#include "lit/bf16.h"

#include <memory>

namespace lit {

// W (out, in) rounded to bf16 and reordered into the blocked layout oneDNN's product kernel reads, so that no
// product repacks it (the plain layout is copied into blocks on every call: 1.4-1.6x the time of an 8-row product).
struct PackedBf16;
struct PackedBf16Deleter {
    void operator()(PackedBf16* p) const;
};
using PackedBf16Ptr = std::unique_ptr<PackedBf16, PackedBf16Deleter>;
// throws Error where bf16_unavailable() is not empty
PackedBf16Ptr pack_bf16(const float* weight, int out, int in);
size_t packed_bytes(const PackedBf16& w);

// x (n, in) @ W^T (in, out) + b -> y (n, out); W as Linear::bf16, b fp32.
void linear_bf16(const Linear& l, const ConstMatRef& x, MatRef y);

}  // namespace lit
