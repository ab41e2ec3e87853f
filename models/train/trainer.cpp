// trainer.cpp - the training loop shared by every variant: only the stage list differs between them.
#include "trainer.h"

#include "distributed.h"
#include "lit/bf16.h"
#include "precision.h"
#include "resume.h"

#include <nlohmann/json.hpp>
#include <torch/csrc/autograd/profiler_legacy.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <thread>

namespace lit::train {

namespace fs = std::filesystem;
using nlohmann::json;

json metadata_json(const Checkpoint& ck, const std::string& key) {
    auto it = ck.metadata().find(key);
    if (it == ck.metadata().end()) throw Error(ck.path() + ": __metadata__ has no '" + key + "'");
    return json::parse(it->second);
}

std::vector<std::string> checkpoint_vocabulary(const Checkpoint& ck) {
    return metadata_json(ck, "vocabulary").get<std::vector<std::string>>();
}

namespace {

std::atomic<bool> stop_requested{false};

uint64_t mix(uint64_t a, uint64_t b) {
    uint64_t z = a * 0x9E3779B97F4A7C15ull + b + 0x632BE59BD9B4E019ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

// parameters with requires_grad
std::vector<torch::optim::OptimizerParamGroup> param_groups(TorchPolicy& p, const TrainConfig& cfg) {
    std::vector<torch::Tensor> trained;
    for (auto& t : p->parameters())
        if (t.requires_grad()) trained.push_back(t);
    return adamw_groups(trained, cfg);
}

}  // namespace

std::vector<torch::optim::OptimizerParamGroup> adamw_groups(const std::vector<torch::Tensor>& params, const TrainConfig& cfg) {
    std::vector<torch::Tensor> decay, no_decay;
    for (const auto& t : params) (t.dim() >= 2 ? decay : no_decay).push_back(t);
    auto opts = [&](double wd) {
        return std::make_unique<torch::optim::AdamWOptions>(
            torch::optim::AdamWOptions(cfg.lr).betas({cfg.beta1, cfg.beta2}).weight_decay(wd));
    };
    std::vector<torch::optim::OptimizerParamGroup> groups;
    groups.emplace_back(decay, opts(cfg.weight_decay));
    groups.emplace_back(no_decay, opts(0.0));
    return groups;
}

void request_stop() { stop_requested = true; }
bool stop_is_requested() { return stop_requested; }
void clear_stop_request() { stop_requested = false; }

void configure_torch_backend() {
    // Debian's LibTorch 1.13 runs Conv2d through its bundled oneDNN (mkldnn). On this project's Intel Xeon
    // (AVX-512) hosts its backward pass returned garbage: gradient norms of 1e11-1e15 that changed from run to
    // run, against 55-87 and identical runs with it off (docs/training.md, "Backend"). LibTorch's own convolution
    // is used unless LIT_TRAIN_MKLDNN=1.
    const char* mkldnn = std::getenv("LIT_TRAIN_MKLDNN");
    at::globalContext().setUserEnabledMkldnn(mkldnn && std::string(mkldnn) == "1");
}

TorchPolicy build_stage_model(const TrainConfig& cfg, int stage, int vocab_size, TorchPolicy* previous) {
    ModelConfig c = cfg.stage_model(cfg.stages[size_t(stage)]);
    c.vocab_size = vocab_size;
    c.validate();
    TorchPolicy p(c);
    init_weights(p, cfg.seed);
    if (!cfg.backbone_init.empty()) {
        const Checkpoint ck = Checkpoint::open(cfg.backbone_init);
        if (load_tensors(p, ck, "backbone.") == 0) throw Error(cfg.backbone_init + ": holds no backbone.* tensor");
    }
    if (!cfg.init.empty() && stage == 0) load_tensors(p, Checkpoint::open(cfg.init));  // every tensor, or an error naming it
    if (previous) {
        copy_tensors(*previous, p, "backbone.");
        copy_tensors(*previous, p, "expert.");
    }
    return p;
}

double learning_rate(const TrainConfig& cfg, int64_t step, int64_t stage_steps) {
    const int64_t warmup = std::min(cfg.warmup_steps, stage_steps / 10 + 1);  // short stages keep most of their steps
    if (step < warmup) return cfg.lr * double(step + 1) / double(warmup);
    const double progress = double(step - warmup) / double(std::max<int64_t>(stage_steps - warmup, 1));
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + std::cos(M_PI * progress)));
}

namespace {

// what every stage of a run shares
struct Run {
    Run(const TrainConfig& c, const TrainOptions& o) : cfg(c), opt(o), device(o.device) {}
    const TrainConfig& cfg;
    const TrainOptions& opt;
    torch::Device device;
    std::optional<DataParallel> dp;  // with more than one rank
    bool writer = true;              // rank 0 writes logs, checkpoints, plots and the resume state
    int64_t shard = 0, shard_begin = 0;  // this rank's rows of every global batch
    fs::path out, resume_dir, ckpt_dir;
    std::string log_path, plot_path;
    std::optional<Dataset> data;
    std::vector<std::string> vocab;
    Normalization norm;
    std::vector<LogRow> log;
    int first_stage = 0;  // the stage this invocation starts in (a resumed run's)
};

// one optimisation step's outcome, the ranks' averages
struct StepOutcome {
    double loss = 0, action = 0, pose = -1;  // pose -1: the stage has no pose loss
    double lr = 0;
    bool applied = false;  // false: the update was skipped for a non-finite loss or gradient
    bool any_rank_stopped = false;
};

// step s of stage k (of n steps). Every randomness comes from (seed, stage, step), so a resumed run draws what
// the original would; the global batch, its augmentation and its flow noise are drawn whole on every rank, so a
// step is the same for any number of ranks, and each rank computes its shard of rows.
StepOutcome optimisation_step(Run& run, int k, int64_t s, int64_t n, TorchPolicy& model, torch::optim::AdamW& optimizer,
                              const std::vector<torch::Tensor>& trained) {
    const TrainConfig& cfg = run.cfg;
    const StageSpec& spec = cfg.stages[size_t(k)];
    const uint64_t step_seed = mix(mix(cfg.seed, uint64_t(k)), uint64_t(s));
    std::mt19937_64 rng(step_seed);
    std::uniform_int_distribution<int64_t> pick(0, run.data->size() - 1);
    std::vector<int64_t> idx(size_t(cfg.batch_size));
    for (auto& i : idx) i = pick(rng);
    const bool images = model->c.uses_images();
    Batch cpu_batch = run.data->batch(idx, run.norm, images);
    if (images) cpu_batch.patches = augment_patches(cpu_batch.patches, model->c, cfg.data, rng);
    torch::manual_seed(step_seed);
    const int64_t F = cfg.flow_samples_per_obs;
    const torch::Tensor tau = torch::rand({int64_t(cfg.batch_size), F});
    const torch::Tensor eps = torch::randn({int64_t(cfg.batch_size), F, model->c.horizon, model->c.action_dim});
    const double pose_count = std::max(1.0, cpu_batch.goal_valid.sum().item<double>()) / double(run.opt.world_size);
    const int64_t b0 = run.shard_begin, b1 = run.shard_begin + run.shard;
    const Batch batch = cpu_batch.rows(b0, b1).to(run.device);

    StepOutcome out;
    out.lr = learning_rate(cfg, s, n);
    for (auto& g : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(out.lr);
    const Bf16Products bf16(cfg.precision == Precision::bf16);
    const Losses losses = model->loss(batch, cfg.flow_samples_per_obs, cfg.pose_weight, spec.freeze_backbone,
                                      tau.slice(0, b0, b1).to(run.device), eps.slice(0, b0, b1).to(run.device),
                                      run.dp ? pose_count : 0.0);
    optimizer.zero_grad();
    losses.total.backward();
    // the scalars to log and the stop request travel with the gradients, averaged over the ranks
    torch::Tensor scalars = torch::tensor({losses.total.item<float>(), losses.action.item<float>(),
                                           losses.pose.defined() ? losses.pose.item<float>() : -1.0f,
                                           stop_requested ? 1.0f : 0.0f});
    if (run.dp) {
        std::vector<torch::Tensor> grads;
        for (auto& t : trained)
            if (t.grad().defined()) grads.push_back(t.grad());
        grads.push_back(scalars);
        run.dp->average(grads);
        out.any_rank_stopped = scalars[3].item<float>() > 0;
    }
    // the norm in double: a float32 sum of squares overflows long before the gradients are unusable
    double sq = 0;
    for (const auto& t : trained)
        if (t.grad().defined()) sq += t.grad().to(torch::kFloat64).square().sum().item<double>();
    const double grad_norm = std::sqrt(sq);
    if (std::isfinite(grad_norm) && grad_norm > cfg.grad_clip)
        for (auto& t : trained)
            if (t.grad().defined()) t.grad().mul_(cfg.grad_clip / (grad_norm + 1e-6));
    out.loss = scalars[0].item<double>(), out.action = scalars[1].item<double>();
    out.pose = losses.pose.defined() ? scalars[2].item<double>() : -1;
    out.applied = std::isfinite(out.loss) && std::isfinite(grad_norm);
    if (out.applied) {
        optimizer.step();
        return out;
    }
    // one batch with a non-finite loss or gradient must not poison the weights: its update is skipped (the values
    // are the ranks' averages, so every rank skips the same step)
    std::string where;
    for (const auto& [name, t] : named_tensors(model))
        if (t.grad().defined() &&
            (!torch::isfinite(t.grad()).all().item<bool>() || t.grad().abs().max().item<double>() > 1e6))
            where += (where.empty() ? "" : ", ") + name + " (max |g| " +
                     std::to_string(t.grad().abs().max().item<double>()) + ")";
    spdlog::warn("stage {} step {}: loss {}, gradient norm {}: update skipped (gradients over 1e6 or non-finite, "
                 "before clipping: {})",
                 spec.name, s + 1, out.loss, grad_norm, where.empty() ? "none" : where);
    return out;
}

void save_stage_model(Run& run, TorchPolicy& model, const StageSpec& spec, const std::string& path, int64_t step) {
    if (!run.writer) return;
    save_policy(model, path, run.norm, run.vocab,
                {{"variant", run.cfg.variant}, {"stage", spec.name}, {"step", std::to_string(step)}});
}

// model, optimiser, then the point they belong to (resume.h)
void save_resume(Run& run, int k, TorchPolicy& model, torch::optim::AdamW& optimizer, int64_t stage_step, int64_t step) {
    if (!run.writer) return;
    fs::create_directories(run.resume_dir);
    save_stage_model(run, model, run.cfg.stages[size_t(k)], resume_model_path(run.resume_dir).string(), step);
    save_optimizer(run.resume_dir, optimizer);
    write_resume_point(run.resume_dir, run.cfg.variant, {k, stage_step, step});
}

// trains stage k of a run from its step `start` (its first `start` steps were done before a resume) until its
// end or a stop; `global` counts the steps of the stages before it. Returns the stage step it reached.
int64_t train_stage(Run& run, int k, int64_t start, int64_t global, TorchPolicy& model, TrainResult& result) {
    const TrainConfig& cfg = run.cfg;
    const TrainOptions& opt = run.opt;
    const StageSpec& spec = cfg.stages[size_t(k)];
    const int64_t n = cfg.stage_steps()[size_t(k)];
    const bool resumed = start > 0;
    for (auto& t : model->backbone->parameters()) t.set_requires_grad(!spec.freeze_backbone);
    model->to(run.device);
    torch::optim::AdamW optimizer(param_groups(model, cfg), torch::optim::AdamWOptions(cfg.lr));
    if (resumed) load_optimizer(run.resume_dir, optimizer);
    if (!resumed && opt.on_stage_start) opt.on_stage_start(spec, model);
    std::vector<torch::Tensor> trained;
    for (auto& t : model->parameters())
        if (t.requires_grad()) trained.push_back(t);
    // the optimiser holds the expert from the start; while it is frozen its gradients stay undefined, so AdamW
    // neither moves nor decays it
    auto train_expert = [&](bool on) {
        for (auto& t : model->expert->parameters()) t.set_requires_grad(on);
    };
    if (start < spec.freeze_expert_steps) train_expert(false);

    spdlog::info("stage {} '{}': conditioning {}, pose decoder {}, backbone {}, {} steps{}, batch {} x {} flow samples, "
                 "{} products", k + 1, spec.name, to_string(model->c.conditioning), to_string(model->c.pose_decoder),
                 spec.freeze_backbone ? "frozen" : "trained", n,
                 spec.freeze_expert_steps ? " (the expert frozen for the first " + std::to_string(spec.freeze_expert_steps) + ")" : "",
                 cfg.batch_size, cfg.flow_samples_per_obs, to_string(cfg.precision));
    Progress progress(spec.name + " (" + std::to_string(k + 1) + "/" + std::to_string(cfg.stages.size()) + ")", n, start);
    LossWindow window;
    double timed_seconds = 0;
    int64_t timed_steps = 0;
    bool any_rank_stopped = false;  // a stop request seen by any rank, agreed at the last step's all-reduce
    int bad_in_a_row = 0;           // consecutive steps skipped for a non-finite loss or gradient
    std::optional<torch::autograd::profiler::RecordProfile> profile;  // the trace is written when it closes
    const bool profiling = !opt.profile_path.empty() && run.writer && k == run.first_stage;
    int64_t s = start;
    for (; s < n; ++s) {
        if (profiling && s == start + 3) profile.emplace(opt.profile_path);  // after 3 warm-up steps
        if (profiling && s == start + 3 + opt.profile_steps) profile.reset();
        if ((run.dp ? any_rank_stopped : bool(stop_requested)) || (opt.stop_after >= 0 && global + s >= opt.stop_after))
            break;
        if (s == spec.freeze_expert_steps && s > 0) train_expert(true);
        const auto t0 = std::chrono::steady_clock::now();
        const StepOutcome step = optimisation_step(run, k, s, n, model, optimizer, trained);
        any_rank_stopped = step.any_rank_stopped;
        if (step.applied) {
            bad_in_a_row = 0;
            window.add(step.loss, step.action, step.pose);
        } else {
            ++result.skipped_steps;
            if (++bad_in_a_row >= 20)  // a run that keeps producing them has diverged
                throw Error("stage " + spec.name + " step " + std::to_string(s + 1) +
                            ": 20 steps in a row had a non-finite loss or gradient (diverged; try a lower lr)");
        }
        const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (s - start >= 2) timed_seconds += dt, ++timed_steps;  // the first steps warm up

        const int64_t done = s + 1;
        if (run.writer && window.steps() > 0 && (done % cfg.log_every == 0 || done == n)) {
            run.log.push_back(window.close(spec.name, global + done, done, step.lr, cfg.batch_size));
            append_log(run.log_path, run.log.back());
        }
        if (opt.progress && run.writer) {
            char m[96];
            if (step.pose >= 0) std::snprintf(m, sizeof m, "action %.4f pose %.4f lr %.2e", step.action, step.pose, step.lr);
            else std::snprintf(m, sizeof m, "action %.4f lr %.2e", step.action, step.lr);
            progress.update(done, m);
        }
        if (done % cfg.checkpoint_every == 0 && done < n) {
            save_stage_model(run, model, spec, (run.ckpt_dir / (spec.name + "_step" + std::to_string(done) + ".safetensors")).string(),
                             global + done);
            save_resume(run, k, model, optimizer, done, global + done);
            if (run.writer) plot_losses(run.log, run.plot_path, cfg.variant);
        }
    }
    profile.reset();
    if (opt.progress && run.writer) progress.finish();
    if (timed_steps > 0)
        result.timing.push_back({spec.name, timed_steps, timed_seconds / double(timed_steps),
                                 double(cfg.batch_size) * double(timed_steps) / timed_seconds});
    if (s < n) save_resume(run, k, model, optimizer, s, global + s);
    return s;
}

}  // namespace

TrainResult run_training(const TrainConfig& cfg, const TrainOptions& opt) {
    cfg.validate();
    stop_requested = false;
    configure_torch_backend();
    const int threads = opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    at::set_num_threads(threads);
    Run run(cfg, opt);
    if (run.device.is_cuda() && !torch::cuda::is_available()) throw Error("--device cuda: this LibTorch has no CUDA device");
    if (cfg.precision == Precision::bf16) {
        if (!run.device.is_cpu()) throw Error("precision bf16: the bf16 products run on the CPU (oneDNN); use fp32 on cuda");
        if (const std::string why = bf16_unavailable(); !why.empty()) throw Error("precision bf16: " + why);
    }

    if (cfg.batch_size % opt.world_size != 0)
        throw Error("batch_size " + std::to_string(cfg.batch_size) + " does not split over " +
                    std::to_string(opt.world_size) + " ranks");
    run.writer = opt.rank == 0;
    if (opt.world_size > 1) {
        run.dp.emplace(opt.world_size, opt.rank, opt.master);
        spdlog::info("rank {} of {} joined at {}", opt.rank, opt.world_size, opt.master);
    }
    run.shard = cfg.batch_size / opt.world_size, run.shard_begin = opt.rank * run.shard;
    run.out = opt.out_dir, run.resume_dir = run.out / "resume", run.ckpt_dir = run.out / "checkpoints";
    fs::create_directories(run.ckpt_dir);
    run.log_path = (run.out / "train_log.jsonl").string(), run.plot_path = (run.out / "loss.png").string();

    // data, decoded once; images only when some stage reads them
    bool need_images = false;
    for (const auto& s : cfg.stages) need_images |= cfg.stage_model(s).uses_images();
    const auto t_load = std::chrono::steady_clock::now();
    run.data.emplace(Dataset::load(opt.data_files, cfg.data, cfg.model, need_images));
    spdlog::info("dataset: {} tasks, {} demos, {} samples{}, loaded in {:.1f} s", run.data->instructions().size(),
                 run.data->demos().size(), run.data->size(), need_images ? "" : " (images not needed, not decoded)",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t_load).count());

    // the inputs' meaning: the vocabulary and normalisation of the run being resumed, of the policy continued
    // (init), or of the pretrained backbone's vocabulary and these data's statistics
    ResumePoint from;
    if (opt.resume) {
        from = read_resume_point(run.resume_dir, cfg.variant);
        const Checkpoint ck = Checkpoint::open(resume_model_path(run.resume_dir).string());
        run.vocab = checkpoint_vocabulary(ck);
        run.norm = normalization_from_json(metadata_json(ck, "normalization"));
        run.log = read_log(run.log_path, from.step);
        if (run.writer) write_log(run.log_path, run.log);
    } else {
        if (!cfg.init.empty()) {
            const Checkpoint init = Checkpoint::open(cfg.init);
            run.vocab = checkpoint_vocabulary(init);
            run.norm = normalization_from_json(metadata_json(init, "normalization"));
        } else {
            run.vocab = cfg.backbone_init.empty() ? run.data->build_vocabulary()
                                                  : checkpoint_vocabulary(Checkpoint::open(cfg.backbone_init));
            run.norm = run.data->compute_statistics();
        }
        if (run.writer) fs::remove(run.log_path);
    }
    run.data->set_vocabulary(run.vocab);
    run.first_stage = from.stage;

    const auto steps = cfg.stage_steps();
    TrainResult result;
    int64_t global = 0;
    for (int k = 0; k < from.stage; ++k) {
        global += steps[size_t(k)];
        result.stage_checkpoints.push_back((run.out / (cfg.stages[size_t(k)].name + ".safetensors")).string());
    }
    std::optional<TorchPolicy> previous;
    if (from.stage > 0 && from.stage_step == 0) {
        // resumed exactly at a stage boundary: the previous stage's final checkpoint seeds this stage
        ModelConfig pc = cfg.stage_model(cfg.stages[size_t(from.stage - 1)]);
        pc.vocab_size = int(run.vocab.size());
        previous.emplace(pc);
        load_tensors(*previous, Checkpoint::open(result.stage_checkpoints.back()));
    }

    for (int k = from.stage; k < int(cfg.stages.size()); ++k) {
        const StageSpec& spec = cfg.stages[size_t(k)];
        const int64_t start = k == from.stage ? from.stage_step : 0;
        TorchPolicy model = build_stage_model(cfg, k, int(run.vocab.size()), previous ? &*previous : nullptr);
        if (start > 0) load_tensors(model, Checkpoint::open(resume_model_path(run.resume_dir).string()));
        const int64_t reached = train_stage(run, k, start, global, model, result);
        if (reached < steps[size_t(k)]) {
            if (run.writer) plot_losses(run.log, run.plot_path, cfg.variant);
            if (run.dp) run.dp->barrier();  // the resume state is whole before any rank returns
            spdlog::info("stopped at {} step {}; continue with --resume", spec.name, reached);
            result.stopped = true;
            result.log = run.log;
            return result;
        }
        global += steps[size_t(k)];
        const std::string stage_path = (run.out / (spec.name + ".safetensors")).string();
        save_stage_model(run, model, spec, stage_path, global);
        result.stage_checkpoints.push_back(stage_path);
        // a resume after this point starts the next stage from this stage's checkpoint
        if (run.writer && k + 1 < int(cfg.stages.size())) write_resume_point(run.resume_dir, cfg.variant, {k + 1, 0, global});
        if (run.writer) plot_losses(run.log, run.plot_path, cfg.variant);
        if (!result.timing.empty())
            spdlog::info("stage '{}' done: {:.3f} s/step, {:.1f} samples/s; wrote {}", spec.name,
                         result.timing.back().seconds_per_step, result.timing.back().samples_per_s, stage_path);
        model->to(torch::kCPU);
        previous.emplace(model);
    }
    result.final_checkpoint = (run.out / "model.safetensors").string();
    if (run.writer) {
        fs::copy_file(result.stage_checkpoints.back(), result.final_checkpoint, fs::copy_options::overwrite_existing);
        fs::remove_all(run.resume_dir);
    }
    if (run.dp) run.dp->barrier();  // every file is written before any rank returns
    result.log = run.log;
    return result;
}

}  // namespace lit::train
