// bench_engine: the `small` LIT policy at batch 1, 4, 8, 16, 64 (ms per request, requests/s, GFLOP/s), OpenBLAS
// sgemm, Eigen and (where libdnnl-dev is installed) oneDNN in fp32 and bf16 on the engine's dominant product shape
// at the same batch, and (built with the trainer) the same
// checkpoint through LibTorch, the trainer's model under NoGradGuard with as many threads as the engine, all in
// the same process, so ratios are fair. LIT_BENCH_CONFIG picks another model yaml, LIT_BENCH_CHECKPOINT a trained
// checkpoint instead of random weights, LIT_BENCH_PRECISION=bf16 the engine's bf16 products. BM_Attention times
// the engine's attention of one forward pass per part of the model, beside (with oneDNN) the same attention as
// batched products over all requests and heads (issue 12's lever). BM_Parts times a whole request per part of
// the forward pass in fp32 and bf16 side by side, for the roofline of scripts/roofline.py (issue 40).
//   build/bench/bench_engine --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include "forward.h"
#include "layers.h"
#include "lit/policy.h"

#ifdef LIT_BENCH_TORCH
#include "model.h"
#include <omp.h>
#endif

#ifdef LIT_BENCH_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#endif

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <cblas.h>

#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <random>

namespace {

constexpr int instruction_tokens = 10;  // "pick up the red cube and place it on the plate"

struct Fixture {
    std::shared_ptr<const lit::Policy> policy;
    std::vector<std::vector<uint8_t>> pixels;
    std::vector<lit::Observation> observations;

    std::string path;

    Fixture() {
        path = (std::filesystem::temp_directory_path() / "bench_small.safetensors").string();
        const char* config = std::getenv("LIT_BENCH_CONFIG");
        const char* checkpoint = std::getenv("LIT_BENCH_CHECKPOINT");
        std::vector<std::string> vocab = {"<unk>", "pick", "up", "the", "red", "cube", "and", "place", "it", "on", "plate"};
        if (checkpoint) path = checkpoint;
        else lit::write_random_checkpoint(path, lit::config_from_yaml_file(config ? config : "configs/models/small.yaml"),
                                          vocab, 1);
        const char* precision = std::getenv("LIT_BENCH_PRECISION");  // fp32 (default) or bf16
        policy = lit::Policy::load(path, {}, lit::CheckpointStorage::mapped,
                                   lit::parse_precision(precision ? precision : "fp32"));
        const int side = policy->config().image_size;
        // a state near the checkpoint's mean: a trained policy refuses one far outside its data (lit::max_state_deviations)
        std::vector<float> state = policy->normalization().state_mean;
        for (size_t i = 0; i < state.size(); ++i) state[i] += 0.1f * policy->normalization().state_std[i] * float(i % 3);
        std::mt19937 rng(3);
        pixels.resize(64 * 2);
        for (auto& p : pixels) {
            p.resize(size_t(side) * side * 3);
            for (auto& v : p) v = uint8_t(rng());
        }
        for (int i = 0; i < 64; ++i) {
            lit::Observation o;
            o.images = {{"agentview", lit::ImageEncoding::raw_rgb8, side, side, pixels[2 * i]},
                        {"wrist", lit::ImageEncoding::raw_rgb8, side, side, pixels[2 * i + 1]}};
            o.instruction = "pick up the red cube and place it on the plate";
            o.state = state;
            o.seed = uint64_t(i);
            observations.push_back(std::move(o));
        }
    }
};

Fixture& fixture() {
    static Fixture f;
    return f;
}

void BM_Engine(benchmark::State& state) {
    auto& f = fixture();
    const int B = int(state.range(0));
    const std::span<const lit::Observation> batch(f.observations.data(), B);
    for (auto _ : state) {
        auto results = f.policy->infer(batch);
        if (!results[0].ok()) state.SkipWithError(results[0].error.c_str());
        benchmark::DoNotOptimize(results);
    }
    const double flops = f.policy->flops_per_request(instruction_tokens) * B;
    state.counters["requests_per_s"] = benchmark::Counter(B, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["GFLOPs"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
    struct rusage usage {};
    getrusage(RUSAGE_SELF, &usage);
    state.counters["peak_rss_MiB"] = double(usage.ru_maxrss) / 1024.0;  // the process so far: model + buffers
}

double thread_cpu_seconds() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

const char* part_names[] = {"stem", "backbone", "interface", "expert", "attention"};

// a whole request per part, state.range(0): precision (0 fp32, 1 bf16), range(1): batch. The engine's own forward
// pass (forward.h) on the fixture's checkpoint with the preprocessing of its observations; the time is the whole
// request (prepare + encode + sample), so fp32 and bf16 are measured in one process, side by side. Rates are per
// second of this thread's CPU time (run it with OMP_NUM_THREADS=1): on a shared machine the wall clock counts
// others' turns. The parts' shares come from as many passes again with the part clocks on (PartTimes), scaled to
// the untimed passes' CPU time, so the clocks cost the request nothing.
void BM_Parts(benchmark::State& state) {
    auto& f = fixture();
    const auto precision = state.range(0) ? lit::Precision::bf16 : lit::Precision::fp32;
    if (const std::string why = lit::precision_unavailable(precision); !why.empty()) return state.SkipWithError(why.c_str());
    const int B = int(state.range(1));
    const lit::Model model(f.policy->config(), f.policy->checkpoint(), precision);
    lit::Workspace ws;
    std::vector<lit::Prepared> inputs(B);
    auto pass = [&] {
        for (int b = 0; b < B; ++b) inputs[b] = std::move(*f.policy->prepare(f.observations[b]).input);
        model.encode(inputs, ws);
        benchmark::DoNotOptimize(model.sample(inputs, ws).data());
    };
    const double cpu0 = thread_cpu_seconds();
    for (auto _ : state) pass();
    const double n = double(state.iterations()), cpu_s = (thread_cpu_seconds() - cpu0) / n;  // per batch
    lit::PartTimes times;
    ws.times = &times;
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < int(n); ++i) pass();
    const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const lit::PartFlops flops = model.flops_per_part(instruction_tokens);
    for (size_t p = 0; p < size_t(lit::Part::count); ++p) {
        const double part_s = times.seconds[p] / wall_s * cpu_s;  // this part's share of the request's CPU time
        state.counters[std::string(part_names[p]) + "_ms"] = part_s * 1e3;  // per batch
        state.counters[std::string(part_names[p]) + "_GFLOPs"] = flops.flops[p] * B / part_s * 1e-9;
        state.counters[std::string(part_names[p]) + "_GFLOP_per_request"] = flops.flops[p] * 1e-9;
    }
    state.counters["requests_per_s"] = benchmark::Counter(B, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["GFLOPs"] = benchmark::Counter(flops.total() * B * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["GFLOP_per_request"] = flops.total() * 1e-9;
}

// the engine's most common product: (rows, d) @ (d, mlp_ratio d), rows = the batch's backbone rows.
void BM_Sgemm(benchmark::State& state) {
    auto& f = fixture();
    const auto& c = f.policy->config();
    const int B = int(state.range(0));
    const int M = B * (instruction_tokens + 1 + c.visual_tokens()), K = c.d_model, N = c.mlp_ratio * c.d_model;
    std::vector<float> a(size_t(M) * K, 0.5f), b(size_t(N) * K, 0.25f), out(size_t(M) * N);
    for (auto _ : state) {
        // out (M, N) = a (M, K) @ b^T, b stored (N, K) like a linear layer's weight
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, M, N, K, 1.0f, a.data(), K, b.data(), K, 0.0f,
                    out.data(), N);
        benchmark::DoNotOptimize(out.data());
    }
    state.counters["GFLOPs"] =
        benchmark::Counter(2.0 * M * N * K * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// the same product through Eigen, as the engine computes it (y = x W^T).
void BM_EigenGemm(benchmark::State& state) {
    using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    auto& f = fixture();
    const auto& c = f.policy->config();
    const int B = int(state.range(0));
    const int M = B * (instruction_tokens + 1 + c.visual_tokens()), K = c.d_model, N = c.mlp_ratio * c.d_model;
    const RowMat a = RowMat::Constant(M, K, 0.5f), w = RowMat::Constant(N, K, 0.25f);
    RowMat out(M, N);
    for (auto _ : state) {
        out.noalias() = a * w.transpose();
        benchmark::DoNotOptimize(out.data());
    }
    state.counters["GFLOPs"] =
        benchmark::Counter(2.0 * M * N * K * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

#ifdef LIT_BENCH_DNNL
// the same product through oneDNN (issue 12's bf16 lever; the engine's `precision: bf16`): the weight converted once,
// the activations converted on every call as a bf16 engine would have to, products accumulated and written in fp32;
// Bf16 = 1 with bf16 operands (AVX512_BF16 where the CPU has it), 0 with fp32 ones (oneDNN's own fp32 kernel).
template <bool Bf16> void dnnl_gemm(benchmark::State& state, int M, int K, int N) {
    using dt = dnnl::memory::data_type;
    using tag = dnnl::memory::format_tag;
    const dt op = Bf16 ? dt::bf16 : dt::f32;
    dnnl::engine engine(dnnl::engine::kind::cpu, 0);
    dnnl::stream stream(engine);
    std::vector<float> a(size_t(M) * K, 0.5f), w(size_t(N) * K, 0.25f), out(size_t(M) * N);
    // x (M, K) row-major; W stored (N, K) like a linear layer's weight = (K, N) in "ba" order; y (M, N)
    dnnl::memory x32({{M, K}, dt::f32, tag::ab}, engine, a.data()), w32({{K, N}, dt::f32, tag::ba}, engine, w.data());
    dnnl::memory x_op({{M, K}, op, tag::ab}, engine), w_op({{K, N}, op, tag::ba}, engine);
    dnnl::memory y({{M, N}, dt::f32, tag::ab}, engine, out.data());
    dnnl::reorder(w32, w_op).execute(stream, w32, w_op);  // once, at load
    dnnl::reorder convert(x32, x_op);
    const dnnl::matmul::primitive_desc pd(dnnl::matmul::desc(x_op.get_desc(), w_op.get_desc(), y.get_desc()), engine);
    dnnl::matmul product(pd);
    for (auto _ : state) {
        convert.execute(stream, x32, x_op);
        product.execute(stream, {{DNNL_ARG_SRC, x_op}, {DNNL_ARG_WEIGHTS, w_op}, {DNNL_ARG_DST, y}});
        stream.wait();
        benchmark::DoNotOptimize(out.data());
    }
    state.SetLabel(pd.impl_info_str());
    state.counters["GFLOPs"] =
        benchmark::Counter(2.0 * M * N * K * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

template <bool Bf16> void BM_DnnlGemm(benchmark::State& state) {
    auto& f = fixture();
    const auto& c = f.policy->config();
    const int B = int(state.range(0));
    dnnl_gemm<Bf16>(state, B * (instruction_tokens + 1 + c.visual_tokens()), c.d_model, c.mlp_ratio * c.d_model);
}

// the machine's best: a square product of state.range(0), large enough for the kernels' full speed, the roofline's
// peak (scripts/roofline.py takes the best of these and of the model's own shapes)
template <bool Bf16> void BM_DnnlPeak(benchmark::State& state) {
    const int n = int(state.range(0));
    dnnl_gemm<Bf16>(state, n, n, n);
}
#endif

// ---- attention: the engine's per-(request, head) products against batched ones ----

// the attention calls of one forward pass, per part of the model: nq queries over nk keys per request, `calls` times
struct AttentionCall {
    int nq, nk, calls;
    bool self;  // queries, keys and values from one (rows, 3d) projection, as the self-attentions have them
};
enum class Part { backbone, interface, expert };

std::vector<AttentionCall> attention_calls(const lit::ModelConfig& c, Part part) {
    const int T = instruction_tokens + 1, V = c.uses_images() ? c.visual_tokens() : 0, L = c.n_layers;
    const int K = c.n_latents, H = c.horizon, N = c.flow_steps;
    switch (part) {
        case Part::backbone: return {{T + V, T + V, L, true}};
        case Part::interface: return {{K, K, L, true}, {K, T, L, false}, {K, V, L, false}};
        case Part::expert: return {{H, H, N * L, true}, {H, K, N * L, false}};  // `lit` conditioning: C_l = Z_l
    }
    return {};
}

// one attention call's operands for B requests, laid out as the engine has them
struct AttentionOperands {
    lit::RowMat qkv, kv, out;
    lit::Segments q_seg, kv_seg;
    AttentionOperands(const AttentionCall& a, int B, int d)
        : qkv(lit::RowMat::Random(int64_t(B) * a.nq, 3 * d)), kv(lit::RowMat::Random(int64_t(B) * a.nk, 2 * d)),
          out(int64_t(B) * a.nq, d) {
        for (int b = 0; b < B; ++b) q_seg.add(a.nq), kv_seg.add(a.nk);
    }
    // where keys and values sit: beside the queries for self-attention, in kv otherwise
    const float* keys(const AttentionCall& a, int d) const { return a.self ? qkv.data() + d : kv.data(); }
    const float* values(const AttentionCall& a, int d) const { return a.self ? qkv.data() + 2 * d : kv.data() + d; }
    int64_t kv_stride(const AttentionCall& a, int d) const { return a.self ? 3 * d : 2 * d; }
};

// the engine's attention of one call on its operands, into out
void engine_attention(const AttentionCall& a, const AttentionOperands& o, int d, int heads, lit::MatRef out) {
    const auto q = o.qkv.leftCols(d);
    if (a.self) lit::attention(q, o.q_seg, o.qkv.middleCols(d, d), o.qkv.rightCols(d), o.q_seg, heads, out);
    else lit::attention(q, o.q_seg, o.kv.leftCols(d), o.kv.rightCols(d), o.kv_seg, heads, out);
}

double attention_flops(const std::vector<AttentionCall>& calls, int B, int d) {
    double f = 0;
    for (const auto& a : calls) f += a.calls * 4.0 * B * a.nq * a.nk * d;  // scores + weighted sum
    return f;
}

// state.range(0): the part (0 backbone, 1 interface, 2 expert), range(1): the batch
void BM_Attention(benchmark::State& state) {
    auto& f = fixture();
    const auto& c = f.policy->config();
    const int d = c.d_model, B = int(state.range(1));
    const auto calls = attention_calls(c, Part(state.range(0)));
    std::vector<AttentionOperands> ops;
    for (const auto& a : calls) ops.emplace_back(a, B, d);
    for (auto _ : state) {
        for (size_t i = 0; i < calls.size(); ++i)
            for (int n = 0; n < calls[i].calls; ++n) engine_attention(calls[i], ops[i], d, c.n_heads, ops[i].out);
        benchmark::DoNotOptimize(ops.back().out.data());
    }
    state.counters["GFLOPs"] =
        benchmark::Counter(attention_flops(calls, B, d) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

#ifdef LIT_BENCH_DNNL
// the same attention as two batched oneDNN matmuls over (request, head) with strided views of the engine's
// operands, the 1/sqrt(hd) scale folded into the first, and the engine's softmax between them
void BM_DnnlAttention(benchmark::State& state) {
    using dt = dnnl::memory::data_type;
    using dims = dnnl::memory::dims;
    auto& f = fixture();
    const auto& c = f.policy->config();
    const int d = c.d_model, B = int(state.range(1));
    const int64_t heads = c.n_heads, hd = d / c.n_heads;
    const auto calls = attention_calls(c, Part(state.range(0)));
    dnnl::engine engine(dnnl::engine::kind::cpu, 0);
    dnnl::stream stream(engine);
    struct Batched {
        dnnl::matmul scores, weighted;
        dnnl::memory q, k, s, v, o;
        lit::RowMat s_rows;
    };
    std::vector<AttentionOperands> ops;
    std::vector<Batched> batched;
    double max_error = 0;
    for (const auto& a : calls) {
        auto& o = ops.emplace_back(a, B, d);
        const int64_t nq = a.nq, nk = a.nk, ldq = 3 * d, ldk = o.kv_stride(a, d);
        // (B, heads, rows, hd) views: request b's rows start at b rows * ld, head h at column h hd
        const dnnl::memory::desc qd({B, heads, nq, hd}, dt::f32, dims{nq * ldq, hd, ldq, 1});
        const dnnl::memory::desc kd({B, heads, hd, nk}, dt::f32, dims{nk * ldk, hd, 1, ldk});  // K^T
        const dnnl::memory::desc sd({B, heads, nq, nk}, dt::f32, dims{heads * nq * nk, nq * nk, nk, 1});
        const dnnl::memory::desc vd({B, heads, nk, hd}, dt::f32, dims{nk * ldk, hd, ldk, 1});
        const dnnl::memory::desc od({B, heads, nq, hd}, dt::f32, dims{nq * d, hd, d, 1});
        dnnl::primitive_attr scaled;
        scaled.set_output_scales(0, {1.0f / std::sqrt(float(hd))});
        const dnnl::matmul::primitive_desc scores_pd(dnnl::matmul::desc(qd, kd, sd), scaled, engine);
        Batched p{dnnl::matmul(scores_pd), dnnl::matmul({dnnl::matmul::desc(sd, vd, od), engine}), {}, {}, {}, {}, {},
                  lit::RowMat(B * heads * nq, nk)};
        p.q = dnnl::memory(qd, engine, o.qkv.data());
        p.k = dnnl::memory(kd, engine, const_cast<float*>(o.keys(a, d)));
        p.s = dnnl::memory(sd, engine, p.s_rows.data());
        p.v = dnnl::memory(vd, engine, const_cast<float*>(o.values(a, d)));
        p.o = dnnl::memory(od, engine, o.out.data());
        // checked once against the engine's attention on the same operands
        p.scores.execute(stream, {{DNNL_ARG_SRC, p.q}, {DNNL_ARG_WEIGHTS, p.k}, {DNNL_ARG_DST, p.s}});
        lit::softmax_rows(p.s_rows);
        p.weighted.execute(stream, {{DNNL_ARG_SRC, p.s}, {DNNL_ARG_WEIGHTS, p.v}, {DNNL_ARG_DST, p.o}});
        stream.wait();
        lit::RowMat reference(o.out.rows(), d);
        engine_attention(a, o, d, c.n_heads, reference);
        max_error = std::max(max_error, double((reference - o.out).cwiseAbs().maxCoeff()));
        state.SetLabel(scores_pd.impl_info_str());
        batched.push_back(std::move(p));
    }
    for (auto _ : state) {
        for (size_t i = 0; i < calls.size(); ++i)
            for (int n = 0; n < calls[i].calls; ++n) {
                auto& p = batched[i];
                p.scores.execute(stream, {{DNNL_ARG_SRC, p.q}, {DNNL_ARG_WEIGHTS, p.k}, {DNNL_ARG_DST, p.s}});
                lit::softmax_rows(p.s_rows);
                p.weighted.execute(stream, {{DNNL_ARG_SRC, p.s}, {DNNL_ARG_WEIGHTS, p.v}, {DNNL_ARG_DST, p.o}});
            }
        stream.wait();
        benchmark::DoNotOptimize(ops.back().out.data());
    }
    state.counters["max_abs_diff"] = max_error;  // against the engine's attention
    state.counters["GFLOPs"] =
        benchmark::Counter(attention_flops(calls, B, d) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
#endif

#ifdef LIT_BENCH_TORCH
// the same checkpoint through LibTorch: the trainer's model (models/train/model.h) with the checkpoint's tensors,
// sampled under NoGradGuard (TorchPolicy::sample: encode once, N Euler steps) on a batch already in model units.
// The engine's figure includes what LibTorch's does not: decoding and resizing the cameras, tokenising and
// normalising, so the comparison is generous to LibTorch.
void BM_LibTorch(benchmark::State& state) {
    auto& f = fixture();
    lit::ModelConfig c = f.policy->config();
    const int B = int(state.range(0));
    at::set_num_threads(omp_get_max_threads());  // the engine's OpenMP team
    lit::train::TorchPolicy model(c);
    lit::train::load_tensors(model, lit::Checkpoint::open(f.path));
    model->eval();
    // as many instruction tokens as the engine's requests have (any ids of the vocabulary: the cost is the same)
    const int64_t T = instruction_tokens, V = int64_t(f.policy->vocabulary().size());
    lit::train::Batch b;
    b.tokens = (torch::arange(1, T + 1, torch::kInt64) % V).repeat({B, 1});
    b.lang_mask = torch::ones({B, T}, torch::kBool);
    b.state = torch::randn({B, c.state_dim});
    b.patches = torch::rand({B, c.visual_tokens(), c.patch_dim()}) * 2 - 1;
    const torch::Tensor noise = torch::randn({B, c.horizon, c.action_dim});
    for (auto _ : state) {
        torch::Tensor actions = model->sample(b, noise);
        benchmark::DoNotOptimize(actions.data_ptr<float>());
    }
    state.counters["requests_per_s"] = benchmark::Counter(B, benchmark::Counter::kIsIterationInvariantRate);
    state.counters["GFLOPs"] = benchmark::Counter(f.policy->flops_per_request(instruction_tokens) * B * 1e-9,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}
#endif

}  // namespace

BENCHMARK(BM_EigenGemm)->Arg(1)->Arg(4)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Engine)->Arg(1)->Arg(4)->Arg(8)->Arg(16)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Parts)->ArgsProduct({{0, 1}, {1, 8, 32}})->Unit(benchmark::kMillisecond);  // CPU time
BENCHMARK(BM_Sgemm)->Arg(1)->Arg(4)->Arg(8)->Arg(16)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Attention)->ArgsProduct({{0, 1, 2}, {1, 8, 64}})->Unit(benchmark::kMillisecond)->UseRealTime();
#ifdef LIT_BENCH_DNNL
BENCHMARK(BM_DnnlAttention)->ArgsProduct({{0, 1, 2}, {1, 8, 64}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DnnlGemm<false>)->Arg(1)->Arg(8)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DnnlGemm<true>)->Arg(1)->Arg(8)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DnnlPeak<false>)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DnnlPeak<true>)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
#endif
#ifdef LIT_BENCH_TORCH
BENCHMARK(BM_LibTorch)->Arg(1)->Arg(4)->Arg(8)->Arg(16)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();
#endif
BENCHMARK_MAIN();
