// test_layers: every numeric kernel of the engine against a plain-loop reference written here.
#include "bf16.h"
#include "layers.h"
#include "lit/noise.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <random>
#include <thread>
#include <tuple>
#include <vector>

namespace {

using lit::RowMat;

RowMat random_matrix(int rows, int cols, unsigned seed, float scale = 1.0f) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> n(0.0f, scale);
    RowMat m(rows, cols);
    for (int i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
    return m;
}

std::vector<float> random_vector(int n, unsigned seed, float mean = 0.0f) {
    RowMat m = random_matrix(1, n, seed);
    std::vector<float> v(m.data(), m.data() + n);
    for (float& x : v) x += mean;
    return v;
}

void expect_near(const RowMat& got, const RowMat& want, float tol) {
    ASSERT_EQ(got.rows(), want.rows());
    ASSERT_EQ(got.cols(), want.cols());
    for (int r = 0; r < got.rows(); ++r)
        for (int c = 0; c < got.cols(); ++c)
            ASSERT_NEAR(got(r, c), want(r, c), tol * (1 + std::abs(want(r, c)))) << "at (" << r << ", " << c << ")";
}

TEST(Layers, LinearMatchesLoops) {
    const int n = 5, in = 7, out = 3;
    RowMat x = random_matrix(n, in, 1), w = random_matrix(out, in, 2);
    std::vector<float> b = random_vector(out, 3);
    RowMat y(n, out), ref(n, out);
    lit::linear({w.data(), b.data(), out, in}, x, y);
    for (int i = 0; i < n; ++i)
        for (int o = 0; o < out; ++o) {
            double s = b[o];
            for (int k = 0; k < in; ++k) s += double(x(i, k)) * w(o, k);
            ref(i, o) = float(s);
        }
    expect_near(y, ref, 1e-5f);
}

TEST(Layers, Bf16RoundsToNearestEven) {
    const auto bits = [](float f) {
        uint16_t b;
        lit::to_bf16(&f, &b, 1);
        return b;
    };
    EXPECT_EQ(bits(1.0f), 0x3F80);
    EXPECT_EQ(bits(-2.5f), 0xC020);                       // exact in bf16
    EXPECT_EQ(bits(1.0f + 0x1p-8f), 0x3F80);              // halfway, the even neighbour is 1.0
    EXPECT_EQ(bits(1.0f + 3 * 0x1p-8f), 0x3F82);          // halfway, the even neighbour is above
    EXPECT_EQ(bits(1.0f + 0x1p-8f + 0x1p-20f), 0x3F81);   // just past halfway: up
    EXPECT_EQ(lit::from_bf16(bits(3.140625f)), 3.140625f);  // representable values come back unchanged
}

TEST(Layers, Bf16LinearIsTheProductOfRoundedOperands) {
    if (const std::string why = lit::bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    // the expert's few rows and the backbone's many, the conv stem's first layer (9 x 3 inputs: no multiple of the
    // packed layout's blocks); y is a block of a wider matrix (a row stride), as the engine's workspaces are. The
    // weight is packed once and serves every row count.
    for (auto [n, in, out] : {std::tuple{3, 40, 24}, std::tuple{150, 128, 512}, std::tuple{1, 64, 576},
                              std::tuple{8, 256, 64}, std::tuple{2048, 27, 16}}) {
        SCOPED_TRACE(std::to_string(n) + "x" + std::to_string(in) + "x" + std::to_string(out));
        RowMat x = random_matrix(n, in, 31), w = random_matrix(out, in, 32, 0.1f);
        std::vector<float> b = random_vector(out, 33);
        std::vector<uint16_t> xb(size_t(n) * in), wb(size_t(out) * in);
        lit::to_bf16(x.data(), xb.data(), xb.size());
        lit::to_bf16(w.data(), wb.data(), wb.size());
        const lit::PackedBf16Ptr packed = lit::pack_bf16(w.data(), out, in);
        EXPECT_GE(lit::packed_bytes(*packed), wb.size() * 2);
        RowMat wide = RowMat::Zero(n, out + 5);
        lit::linear({w.data(), b.data(), out, in, packed.get()}, x, wide.leftCols(out));
        RowMat ref(n, out), fp32(n, out);
        for (int i = 0; i < n; ++i)
            for (int o = 0; o < out; ++o) {
                double s = b[o], s32 = b[o];
                for (int k = 0; k < in; ++k) {
                    s += double(lit::from_bf16(xb[size_t(i) * in + k])) * lit::from_bf16(wb[size_t(o) * in + k]);
                    s32 += double(x(i, k)) * w(o, k);
                }
                ref(i, o) = float(s), fp32(i, o) = float(s32);
            }
        expect_near(wide.leftCols(out), ref, 1e-5f);  // fp32 accumulation of the rounded operands
        EXPECT_EQ(wide.rightCols(5).cwiseAbs().maxCoeff(), 0.0f);  // nothing written beside the block
        // and it is not the fp32 product: the operands were rounded
        EXPECT_GT((wide.leftCols(out) - fp32).cwiseAbs().maxCoeff(), 1e-3f);
    }
}

// what a server's workers and an evaluation's robots do: many threads running bf16 products at once, of
// different layers (shapes and weights) and of the same one. oneDNN's library-managed scratchpad is one buffer
// shared by every primitive; each thread must get exactly the product it gets alone.
TEST(Layers, Bf16ProductsFromManyThreadsAtOnceEqualTheirProductAlone) {
    if (const std::string why = lit::bf16_unavailable(); !why.empty()) GTEST_SKIP() << why;
    struct Case {
        int n, in, out;
        RowMat x, w;
        std::vector<float> b;
        lit::PackedBf16Ptr wb;
        RowMat alone;
    };
    std::vector<Case> cases;
    const std::vector<std::tuple<int, int, int>> shapes = {{1, 64, 256}, {8, 256, 64}, {1, 64, 256}, {150, 128, 512}};
    for (size_t i = 0; i < shapes.size(); ++i) {
        const auto [n, in, out] = shapes[i];
        Case c{n, in, out, random_matrix(n, in, 40 + int(i)), random_matrix(out, in, 50 + int(i), 0.1f),
               random_vector(out, 60 + int(i)), nullptr, RowMat(n, out)};
        c.wb = lit::pack_bf16(c.w.data(), out, in);
        lit::linear({c.w.data(), c.b.data(), out, in, c.wb.get()}, c.x, c.alone);
        cases.push_back(std::move(c));
    }
    std::atomic<int> mismatches{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
        threads.emplace_back([&, t] {
            for (int rep = 0; rep < 300; ++rep) {
                const Case& c = cases[size_t(t + rep) % cases.size()];
                RowMat y(c.n, c.out);
                lit::linear({c.w.data(), c.b.data(), c.out, c.in, c.wb.get()}, c.x, y);
                if (y != c.alone) ++mismatches;
            }
        });
    for (auto& t : threads) t.join();
    EXPECT_EQ(mismatches, 0) << "of 1200 products";
}

TEST(Layers, Conv3x3Stride2MatchesDirectConvolution) {
    // two 6x5 images (odd width: the last column has no right neighbour in the window), 3 -> 4 channels
    const int n = 2, h = 6, w = 5, c_in = 3, c_out = 4, ho = h / 2, wo = w / 2;
    RowMat x = random_matrix(n * h * w, c_in, 21), kernel = random_matrix(c_out, c_in * 9, 22);
    std::vector<float> b = random_vector(c_out, 23);
    RowMat cols(n * ho * wo, c_in * 9), y(n * ho * wo, c_out), ref(n * ho * wo, c_out);
    lit::conv3x3_s2({kernel.data(), b.data(), c_out, c_in * 9}, x, n, h, w, cols, y);
    // torch's Conv2d(stride 2, padding 1): out[o](oy, ox) = b[o] + sum W[o][ci][ky][kx] in[ci](2oy-1+ky, 2ox-1+kx)
    for (int img = 0; img < n; ++img)
        for (int oy = 0; oy < ho; ++oy)
            for (int ox = 0; ox < wo; ++ox)
                for (int o = 0; o < c_out; ++o) {
                    double s = b[o];
                    for (int ci = 0; ci < c_in; ++ci)
                        for (int ky = 0; ky < 3; ++ky)
                            for (int kx = 0; kx < 3; ++kx) {
                                const int iy = 2 * oy - 1 + ky, ix = 2 * ox - 1 + kx;
                                if (iy < 0 || iy >= h || ix < 0 || ix >= w) continue;
                                s += double(kernel(o, ci * 9 + ky * 3 + kx)) * x((img * h + iy) * w + ix, ci);
                            }
                    ref((img * ho + oy) * wo + ox, o) = float(s);
                }
    expect_near(y, ref, 1e-5f);
}

TEST(Layers, LayerNormMatchesLoops) {
    const int n = 4, d = 16;
    RowMat x = random_matrix(n, d, 4, 3.0f);
    x.array() += 2.0f;  // a non-zero mean must be removed
    std::vector<float> g = random_vector(d, 5, 1.0f), b = random_vector(d, 6);
    RowMat y(n, d), plain(n, d), ref(n, d), ref_plain(n, d);
    lit::layer_norm({g.data(), b.data(), d}, x, y);
    lit::layer_norm({}, x, plain);
    for (int i = 0; i < n; ++i) {
        double mean = 0, var = 0;
        for (int k = 0; k < d; ++k) mean += x(i, k);
        mean /= d;
        for (int k = 0; k < d; ++k) var += (x(i, k) - mean) * (x(i, k) - mean);
        var /= d;
        for (int k = 0; k < d; ++k) {
            const double norm = (x(i, k) - mean) / std::sqrt(var + 1e-5);
            ref_plain(i, k) = float(norm);
            ref(i, k) = float(norm * g[k] + b[k]);
        }
    }
    expect_near(y, ref, 1e-5f);
    expect_near(plain, ref_plain, 1e-5f);
}

TEST(Layers, ModulateAndGatedResidual) {
    const int n = 3, d = 8;
    RowMat y = random_matrix(n, d, 7), x = random_matrix(n, d, 8), r = random_matrix(n, d, 9);
    std::vector<float> shift = random_vector(d, 10), scale = random_vector(d, 11), gate = random_vector(d, 12);
    RowMat want_y = y, want_x = x;
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < d; ++k) {
            want_y(i, k) = y(i, k) * (1 + scale[k]) + shift[k];
            want_x(i, k) = x(i, k) + gate[k] * r(i, k);
        }
    lit::modulate(y, shift.data(), scale.data());
    lit::add_gated(x, r, gate.data());
    expect_near(y, want_y, 1e-6f);
    expect_near(x, want_x, 1e-6f);
}

TEST(Layers, Activations) {
    RowMat x = random_matrix(2, 9, 13, 2.0f), g = x, s = x;
    lit::gelu(g);
    lit::silu(s);
    for (int i = 0; i < x.size(); ++i) {
        const double v = x.data()[i];
        EXPECT_NEAR(g.data()[i], 0.5 * v * (1 + std::erf(v / std::sqrt(2.0))), 1e-6);
        EXPECT_NEAR(s.data()[i], v / (1 + std::exp(-v)), 1e-6);
    }
}

TEST(Layers, SoftmaxRowsMatchesLoopsWithLargeLogits) {
    RowMat s(2, 3);
    s << 1000, 1001, 1002, -5, 0, 5;  // exp(1000) overflows unless the row max is subtracted
    const RowMat logits = s;
    lit::softmax_rows(s);
    for (int r = 0; r < 2; ++r) {
        double z = 0;
        for (int c = 0; c < 3; ++c) z += std::exp(double(logits(r, c) - logits(r, 2)));
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(s(r, c), std::exp(double(logits(r, c) - logits(r, 2))) / z, 1e-6);
    }
}

TEST(Layers, SincosEmbeddingMatchesOpenpiFormula) {
    const int d = 16;
    std::vector<float> e(d);
    for (float tau : {0.0f, 0.3f, 1.0f}) {
        lit::sincos_embedding(tau, d, e.data());
        for (int i = 0; i < d / 2; ++i) {
            const double period = 4e-3 * std::pow(4.0 / 4e-3, double(i) / (d / 2 - 1));
            EXPECT_NEAR(e[i], std::sin(2 * M_PI * tau / period), 1e-5);
            EXPECT_NEAR(e[d / 2 + i], std::cos(2 * M_PI * tau / period), 1e-5);
        }
    }
}

// multi-head attention per request against a triple loop, with requests of different lengths in one batch.
// softmax(q k^T / sqrt(hd)) v per request and head, in double
RowMat reference_attention(const RowMat& q, const lit::Segments& qs, const RowMat& k, const RowMat& v,
                           const lit::Segments& ks, int heads) {
    const int hd = int(q.cols()) / heads;
    RowMat ref(qs.total, q.cols());
    for (int b = 0; b < qs.size(); ++b)
        for (int h = 0; h < heads; ++h)
            for (int i = 0; i < qs.length[b]; ++i) {
                std::vector<double> w(ks.length[b]);
                double mx = -1e30, z = 0;
                for (int j = 0; j < ks.length[b]; ++j) {
                    double s = 0;
                    for (int c = 0; c < hd; ++c) s += q(qs.offset[b] + i, h * hd + c) * k(ks.offset[b] + j, h * hd + c);
                    w[j] = s / std::sqrt(double(hd));
                    mx = std::max(mx, w[j]);
                }
                for (double& x : w) z += (x = std::exp(x - mx));
                for (int c = 0; c < hd; ++c) {
                    double acc = 0;
                    for (int j = 0; j < ks.length[b]; ++j) acc += w[j] / z * v(ks.offset[b] + j, h * hd + c);
                    ref(qs.offset[b] + i, h * hd + c) = ks.length[b] ? float(acc) : 0.0f;
                }
            }
    return ref;
}

// tiny heads, and the engine's own shapes: heads of 16 and 32 columns (compiled for them), query counts that are
// not a multiple of the kernel's block of rows, key counts that are not a multiple of its vector, views into a
// wider matrix (the qkv projection's row stride), a request with no keys
TEST(Layers, AttentionPerRequestMatchesLoops) {
    struct Case {
        int d, heads;
        std::vector<int> nq, nk;
    };
    for (const Case& c : {Case{12, 3, {2, 5, 1}, {4, 1, 6}}, Case{64, 4, {139, 8}, {139, 100}},
                          Case{128, 4, {100, 9}, {11, 128}}, Case{40, 2, {17, 3}, {33, 0}}}) {
        SCOPED_TRACE("d " + std::to_string(c.d) + ", heads " + std::to_string(c.heads));
        lit::Segments qs, ks;
        for (size_t b = 0; b < c.nq.size(); ++b) qs.add(c.nq[b]), ks.add(c.nk[b]);
        // queries, keys and values as column blocks of one (rows, 3d) matrix, keys a second request's rows
        RowMat qkv = random_matrix(std::max(qs.total, ks.total), 3 * c.d, 14, 2.0f);
        const RowMat q = qkv.topRows(qs.total).leftCols(c.d), k = qkv.topRows(ks.total).middleCols(c.d, c.d),
                     v = qkv.topRows(ks.total).rightCols(c.d);
        RowMat out = RowMat::Constant(qs.total, c.d + 3, 7.0f);  // a view into a wider matrix, too
        lit::attention(qkv.topRows(qs.total).leftCols(c.d), qs, qkv.topRows(ks.total).middleCols(c.d, c.d),
                       qkv.topRows(ks.total).rightCols(c.d), ks, c.heads, out.leftCols(c.d));
        expect_near(out.leftCols(c.d), reference_attention(q, qs, k, v, ks, c.heads), 1e-5f);
        EXPECT_EQ(out.rightCols(3), RowMat::Constant(qs.total, 3, 7.0f));  // nothing written beside the view
    }
}

// the read-out's weights: the softmax of each head averaged over heads, against the same loop reference; the
// output is unchanged by asking for them, and a batch of several requests is refused.
TEST(Layers, AttentionWeightsAreTheHeadMeanOfTheSoftmax) {
    const int d = 12, heads = 3, hd = d / heads;
    lit::Segments qs, ks;
    qs.add(5), ks.add(7);
    RowMat q = random_matrix(qs.total, d, 24), k = random_matrix(ks.total, d, 25), v = random_matrix(ks.total, d, 26);
    RowMat out(qs.total, d), plain(qs.total, d), weights, ref = RowMat::Zero(5, 7);
    lit::attention(q, qs, k, v, ks, heads, out, &weights);
    lit::attention(q, qs, k, v, ks, heads, plain);
    EXPECT_EQ(out, plain);
    for (int h = 0; h < heads; ++h)
        for (int i = 0; i < 5; ++i) {
            std::vector<double> w(7);
            double mx = -1e30, z = 0;
            for (int j = 0; j < 7; ++j) {
                double s = 0;
                for (int c = 0; c < hd; ++c) s += q(i, h * hd + c) * k(j, h * hd + c);
                mx = std::max(mx, w[j] = s / std::sqrt(double(hd)));
            }
            for (double& x : w) z += (x = std::exp(x - mx));
            for (int j = 0; j < 7; ++j) ref(i, j) += float(w[j] / z / heads);
        }
    ASSERT_EQ(weights.rows(), 5);
    ASSERT_EQ(weights.cols(), 7);
    expect_near(weights, ref, 1e-6f);
    qs.add(2), ks.add(3);
    RowMat q2 = random_matrix(qs.total, d, 27), k2 = random_matrix(ks.total, d, 28), out2(qs.total, d);
    EXPECT_THROW(lit::attention(q2, qs, k2, k2, ks, heads, out2, &weights), std::runtime_error);
}

TEST(Layers, BufferReusesMemory) {
    lit::Buffer buf;
    const float* first = buf.view(64, 32).data();
    EXPECT_EQ(buf.view(8, 8).data(), first);  // smaller views reuse the same memory
    EXPECT_EQ(buf.view(64, 32).data(), first);
}

TEST(Noise, DeterministicAndStandardNormal) {
    const size_t n = 200001;  // odd: the last Box-Muller pair is half used
    std::vector<float> a(n), b(n), c(n);
    lit::gaussian_noise(42, a.data(), n);
    lit::gaussian_noise(42, b.data(), n);
    lit::gaussian_noise(43, c.data(), n);
    EXPECT_EQ(a, b);
    EXPECT_NE(a, c);
    double mean = 0, var = 0;
    for (float x : a) mean += x;
    mean /= n;
    for (float x : a) var += (x - mean) * (x - mean);
    var /= n;
    EXPECT_NEAR(mean, 0.0, 0.01);
    EXPECT_NEAR(var, 1.0, 0.01);
    // the first values are fixed by the spec (docs/model.md): SplitMix64(seed 0) + Box-Muller
    std::vector<float> first(2);
    lit::gaussian_noise(0, first.data(), 2);
    uint64_t state = 0;
    auto next = [&] {
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return double((z ^ (z >> 31)) >> 40) / 16777216.0;
    };
    const double u1 = next(), u2 = next(), r = std::sqrt(-2 * std::log(1 - u1));
    EXPECT_FLOAT_EQ(first[0], float(r * std::cos(2 * M_PI * u2)));
    EXPECT_FLOAT_EQ(first[1], float(r * std::sin(2 * M_PI * u2)));
}

}  // namespace
