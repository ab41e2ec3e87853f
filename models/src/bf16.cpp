// bf16.cpp - oneDNN's matmul with bf16 operands and fp32 accumulation and output (lit/bf16.h).
#include "bf16.h"

#include "lit/error.h"

#ifdef LIT_WITH_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#endif

#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <tuple>

namespace lit {

void to_bf16(const float* x, uint16_t* out, size_t n) {
    for (size_t i = 0; i < n; ++i) {
        uint32_t u;
        std::memcpy(&u, &x[i], 4);
        // add half an ulp of bf16, plus one where the kept part is odd (ties to even), then truncate
        out[i] = uint16_t((u + 0x7FFFu + ((u >> 16) & 1u)) >> 16);
    }
}

float from_bf16(uint16_t b) {
    const uint32_t u = uint32_t(b) << 16;
    float f;
    std::memcpy(&f, &u, 4);
    return f;
}

#ifdef LIT_WITH_DNNL

namespace {

using dt = dnnl::memory::data_type;
using dims = dnnl::memory::dims;

dnnl::engine& cpu() {
    static dnnl::engine e(dnnl::engine::kind::cpu, 0);
    return e;
}

// a product's primitive and the layouts of its operands and of its scratchpad
struct Product {
    dnnl::memory::desc a, b, bias, c, scratch;
    dnnl::matmul matmul;
};

// how B is laid out: dense row-major (k, n), the rows of an (n, k) matrix, or packed (pack_bf16)
enum class Layout { rows, columns, packed };

// the layout pack_bf16 gives a (k, n) weight: the one oneDNN's kernel picks for it, asked with a mid-sized product
// (the blocking depends on k and n, not on the rows, so the packed weight serves every batch)
dnnl::memory::desc packed_layout(int64_t k, int64_t n) {
    const dnnl::memory::desc a({32, k}, dt::bf16, dims{k, 1}), c({32, n}, dt::f32, dims{n, 1});
    const dnnl::memory::desc any({k, n}, dt::bf16, dnnl::memory::format_tag::any);
    return dnnl::matmul::primitive_desc(dnnl::matmul::desc(a, any, c), cpu()).weights_desc();
}

// the shape and layouts a primitive is made for
using ProductKey = std::tuple<int64_t, int64_t, int64_t, int64_t, Layout, bool>;  // m, k, n, ldc, B, bias

// one primitive per shape, made once: creating a primitive descriptor costs more than a small product. Its
// scratchpad is the caller's (scratchpad_mode::user): the library's own is one buffer shared by every primitive,
// so two threads running products at once would overwrite each other's partial results.
class Products {
public:
    const Product& get(int64_t m, int64_t k, int64_t n, int64_t ldc, Layout layout, bool has_bias) {
        std::lock_guard lock(mutex_);
        auto& p = cache_[{m, k, n, ldc, layout, has_bias}];
        if (!p) {
            const dnnl::memory::desc a({m, k}, dt::bf16, dims{k, 1});
            const dnnl::memory::desc b = layout == Layout::packed ? packed_layout(k, n)
                                         : dnnl::memory::desc({k, n}, dt::bf16, layout == Layout::columns ? dims{1, k} : dims{n, 1});
            const dnnl::memory::desc bias = has_bias ? dnnl::memory::desc({1, n}, dt::f32, dims{n, 1}) : dnnl::memory::desc();
            const dnnl::memory::desc c({m, n}, dt::f32, dims{ldc, 1});
            dnnl::primitive_attr attr;
            attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
            const dnnl::matmul::primitive_desc pd(has_bias ? dnnl::matmul::desc(a, b, bias, c) : dnnl::matmul::desc(a, b, c),
                                                  attr, cpu());
            p = std::make_unique<Product>(Product{a, b, bias, c, pd.scratchpad_desc(), dnnl::matmul(pd)});
        }
        return *p;
    }

private:
    std::mutex mutex_;
    std::map<ProductKey, std::unique_ptr<Product>> cache_;
};

Products& products() {
    static Products p;
    return p;
}

}  // namespace

std::string bf16_unavailable() {
    static const std::string why = [] {
        try {
            // the implementation oneDNN picks for a small product: a reference kernel means no bf16 instructions
            const dnnl::memory::desc x({4, 32}, dt::bf16, dims{32, 1}), w({32, 16}, dt::bf16, dims{1, 32});
            const dnnl::memory::desc y({4, 16}, dt::f32, dims{16, 1});
            const dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(x, w, y), cpu());
            const std::string impl = pd.impl_info_str();
            if (impl.find("ref") != std::string::npos)
                return "oneDNN has only its reference bf16 kernel on this CPU (" + impl + "): no AVX512_BF16 or AMX";
            return std::string();
        } catch (const dnnl::error& e) {
            return std::string("oneDNN runs no bf16 product on this CPU: ") + e.what();
        }
    }();
    return why;
}

namespace {

using AlignedBytes = Eigen::aligned_allocator<uint8_t>;  // 64 bytes with AVX-512, as oneDNN's kernels prefer

// a product's primitive and this thread's memory objects for its operands: a call only points them at its data
// (constructing them and an argument map on every call cost a small model a tenth of its time at batch 1)
struct Bound {
    const Product* product;
    dnnl::memory a, b, c, bias, scratch;
};

Bound& bound(int64_t m, int64_t k, int64_t n, int64_t ldc, Layout layout, bool has_bias) {
    thread_local std::map<ProductKey, Bound> cache;
    const ProductKey key{m, k, n, ldc, layout, has_bias};
    auto it = cache.find(key);
    if (it == cache.end()) {
        const Product& p = products().get(m, k, n, ldc, layout, has_bias);
        auto unbound = [](const dnnl::memory::desc& d) { return dnnl::memory(d, cpu(), DNNL_MEMORY_NONE); };
        it = cache.emplace(key, Bound{&p, unbound(p.a), unbound(p.b), unbound(p.c), unbound(p.bias), unbound(p.scratch)}).first;
    }
    return it->second;
}

// C = A B [+ bias] with the bound primitive, on this thread's stream and scratchpad; B is the bound b pointed at
// b_data, or (packed weights) a memory object of its own
void run(Bound& p, const uint16_t* a, const dnnl::memory& b, const float* bias, float* c) {
    // this thread's scratchpad, reused, 64-byte aligned as oneDNN's kernels prefer
    thread_local std::vector<uint8_t> scratch;
    const size_t size = p.product->scratch.get_size(), need = size + 64;
    if (scratch.size() < need) scratch.resize(need);
    void* aligned = scratch.data();
    size_t space = scratch.size();
    std::align(64, size, aligned, space);
    thread_local dnnl::stream stream(cpu());
    p.a.set_data_handle(const_cast<uint16_t*>(a));
    p.c.set_data_handle(c);
    p.scratch.set_data_handle(aligned);
    dnnl_exec_arg_t args[5] = {{DNNL_ARG_SRC, p.a.get()}, {DNNL_ARG_WEIGHTS, b.get()}, {DNNL_ARG_DST, p.c.get()},
                               {DNNL_ARG_SCRATCHPAD, p.scratch.get()}, {DNNL_ARG_BIAS, p.bias.get()}};
    if (bias) p.bias.set_data_handle(const_cast<float*>(bias));
    if (dnnl_primitive_execute(p.product->matmul.get(), stream.get(), bias ? 5 : 4, args) != dnnl_success)
        throw Error("bf16 product: oneDNN failed to run a product");
}

}  // namespace

struct PackedBf16 {
    std::vector<uint8_t, AlignedBytes> bytes;  // packed_layout(k, n)
    dnnl::memory memory;                       // over bytes; only read, by any thread
};

void PackedBf16Deleter::operator()(PackedBf16* p) const { delete p; }

size_t packed_bytes(const PackedBf16& w) { return w.bytes.size(); }

PackedBf16Ptr pack_bf16(const float* weight, int out, int in) {
    if (const std::string why = bf16_unavailable(); !why.empty()) throw Error("bf16 weights: " + why);
    std::vector<uint16_t> plain(size_t(out) * in);  // W (out, in) = (k, n) with its rows as columns
    to_bf16(weight, plain.data(), plain.size());
    const dnnl::memory::desc from({in, out}, dt::bf16, dims{1, in}), to = packed_layout(in, out);
    PackedBf16Ptr w(new PackedBf16{std::vector<uint8_t, AlignedBytes>(to.get_size()), {}});
    w->memory = dnnl::memory(to, cpu(), w->bytes.data());
    dnnl::memory src(from, cpu(), plain.data());
    dnnl::stream stream(cpu());
    dnnl::reorder(src, w->memory).execute(stream, src, w->memory);
    stream.wait();
    return w;
}

void matmul_bf16(const uint16_t* a, const uint16_t* b, bool b_rows_are_columns, const float* bias, float* c,
                 int64_t m, int64_t k, int64_t n, int64_t ldc) {
    if (m == 0 || n == 0) return;
    if (const std::string why = bf16_unavailable(); !why.empty()) throw Error("bf16 product: " + why);
    Bound& p = bound(m, k, n, ldc, b_rows_are_columns ? Layout::columns : Layout::rows, bias != nullptr);
    p.b.set_data_handle(const_cast<uint16_t*>(b));
    run(p, a, p.b, bias, c);
}

void linear_bf16(const Linear& l, const ConstMatRef& x, MatRef y) {
    const int64_t n = x.rows();
    if (n == 0) return;
    // the activations, rounded to bf16 into this thread's reused buffer
    thread_local std::vector<uint16_t> xb;
    if (xb.size() < size_t(n * l.in)) xb.resize(size_t(n * l.in));
    for (int64_t r = 0; r < n; ++r) to_bf16(x.row(r).data(), xb.data() + r * l.in, size_t(l.in));
    run(bound(n, l.in, l.out, y.outerStride(), Layout::packed, l.bias != nullptr), xb.data(), l.bf16->memory, l.bias,
        y.data());
}

#else

struct PackedBf16 {};
void PackedBf16Deleter::operator()(PackedBf16* p) const { delete p; }
size_t packed_bytes(const PackedBf16&) { return 0; }
PackedBf16Ptr pack_bf16(const float*, int, int) { throw Error("bf16 weights: " + bf16_unavailable()); }

std::string bf16_unavailable() { return "this build has no oneDNN (install libdnnl-dev and rebuild)"; }

void matmul_bf16(const uint16_t*, const uint16_t*, bool, const float*, float*, int64_t, int64_t, int64_t, int64_t) {
    throw Error("bf16 product: " + bf16_unavailable());
}

void linear_bf16(const Linear&, const ConstMatRef&, MatRef) { throw Error(bf16_unavailable()); }

#endif

}  // namespace lit
