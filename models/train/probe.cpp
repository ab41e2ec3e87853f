// probe.cpp - per-dimension flow loss and sampled-chunk error of a checkpoint on fixed draws (probe.h).
#include "probe.h"

#include "trainer.h"

#include "lit/checkpoint.h"
#include "lit/error.h"

#include <algorithm>
#include <numeric>
#include <random>

namespace lit::train {

using nlohmann::json;
using torch::Tensor;

LoadedPolicy load_torch_policy(const std::string& path) {
    const Checkpoint ck = Checkpoint::open(path);
    LoadedPolicy out;
    out.vocabulary = checkpoint_vocabulary(ck);
    out.norm = normalization_from_json(metadata_json(ck, "normalization"));
    ModelConfig c = config_from_json(metadata_json(ck, "config"));
    c.vocab_size = int(out.vocabulary.size());
    out.policy = TorchPolicy(c);
    load_tensors(out.policy, ck);
    out.policy->eval();
    return out;
}

ProbeResult probe_policy(TorchPolicy& p, const Dataset& data, const Normalization& norm, const ProbeOptions& o) {
    torch::NoGradGuard no_grad;
    const ModelConfig& c = p->c;
    const int64_t N = std::min(o.samples, data.size()), F = o.flow_samples, H = c.horizon, A = c.action_dim;
    if (N < 1) throw Error("probe: the data hold no sample");
    if (c.uses_images() && !data.has_images()) throw Error("probe: this policy reads images; load the data with them");
    // every draw up front, from the seed alone: the same draws for any checkpoint and any batch size
    std::mt19937_64 rng(o.seed);
    std::vector<int64_t> ids(size_t(data.size()));
    std::iota(ids.begin(), ids.end(), 0);
    std::shuffle(ids.begin(), ids.end(), rng);
    ids.resize(size_t(N));
    torch::manual_seed(o.seed);
    const Tensor tau = torch::rand({N, F}), eps = torch::randn({N, F, H, A}), noise = torch::randn({N, H, A});

    Tensor flow_sq = torch::zeros({A}, torch::kFloat64), chunk_sq = torch::zeros({H, A}, torch::kFloat64);
    Tensor band_sq = torch::zeros({4}, torch::kFloat64), band_n = torch::zeros({4}, torch::kFloat64);
    for (int64_t b0 = 0; b0 < N; b0 += o.batch) {
        const int64_t b1 = std::min(N, b0 + o.batch);
        Batch b = data.batch(std::span<const int64_t>(ids).subspan(size_t(b0), size_t(b1 - b0)), norm, c.uses_images());
        if (o.goal == ProbeGoal::withheld) b.goal.zero_();
        const auto enc = p->encode(b, true);
        const Tensor target = b.actions.unsqueeze(1), e = eps.slice(0, b0, b1);
        const Tensor tt = tau.slice(0, b0, b1).view({b1 - b0, F, 1, 1});
        const Tensor v = p->expert(e + tt * (target - e), tau.slice(0, b0, b1), enc.cond);
        const Tensor sq = (v - (target - e)).square();  // (b, F, H, A)
        flow_sq += sq.sum({0, 1, 2}).to(torch::kFloat64);
        const Tensor band = (tau.slice(0, b0, b1) * 4).floor().clamp(0, 3).to(torch::kInt64).reshape({-1});
        band_sq.index_add_(0, band, sq.mean({2, 3}).reshape({-1}).to(torch::kFloat64));
        band_n.index_add_(0, band, torch::ones({band.size(0)}, torch::kFloat64));
        const Tensor chunk = p->sample(b, noise.slice(0, b0, b1));
        chunk_sq += (chunk - b.actions).square().sum(0).to(torch::kFloat64);
    }
    ProbeResult r;
    r.samples = N;
    const Tensor flow = flow_sq / double(N * F * H), per_dim = chunk_sq.sum(0) / double(N * H),
                 per_step = chunk_sq.sum(1) / double(N * A);
    for (int64_t a = 0; a < A; ++a) r.flow_loss.push_back(flow[a].item<double>()), r.chunk_mse.push_back(per_dim[a].item<double>());
    for (int64_t h = 0; h < H; ++h) r.chunk_mse_step.push_back(per_step[h].item<double>());
    const Tensor bands = band_sq / band_n.clamp_min(1);
    for (int64_t k = 0; k < 4; ++k) r.flow_loss_by_tau.push_back(bands[k].item<double>());
    r.flow_loss_mean = flow.mean().item<double>();
    r.chunk_mse_mean = per_dim.mean().item<double>();
    return r;
}

json ProbeResult::to_json() const {
    return {{"samples", samples}, {"flow_loss", flow_loss}, {"flow_loss_mean", flow_loss_mean}, {"chunk_mse", chunk_mse},
            {"chunk_mse_mean", chunk_mse_mean}, {"chunk_mse_per_step", chunk_mse_step},
            {"flow_loss_by_tau", flow_loss_by_tau}};
}

}  // namespace lit::train
