// trainer.cpp - the training loop shared by every variant: only the stage list differs between them.
#include "trainer.h"

#include "distributed.h"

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

namespace {

std::atomic<bool> stop_requested{false};

uint64_t mix(uint64_t a, uint64_t b) {
    uint64_t z = a * 0x9E3779B97F4A7C15ull + b + 0x632BE59BD9B4E019ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

json metadata_json(const Checkpoint& ck, const std::string& key) {
    auto it = ck.metadata().find(key);
    if (it == ck.metadata().end()) throw Error(ck.path() + ": __metadata__ has no '" + key + "'");
    return json::parse(it->second);
}

std::vector<std::string> checkpoint_vocabulary(const Checkpoint& ck) {
    return metadata_json(ck, "vocabulary").get<std::vector<std::string>>();
}

// parameters with requires_grad
std::vector<torch::optim::OptimizerParamGroup> param_groups(TorchPolicy& p, const TrainConfig& cfg) {
    std::vector<torch::Tensor> trained;
    for (auto& t : p->parameters())
        if (t.requires_grad()) trained.push_back(t);
    return adamw_groups(trained, cfg);
}

struct ResumeState {
    int stage = 0;
    int64_t stage_step = 0;  // steps of that stage already done
};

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

TrainResult run_training(const TrainConfig& cfg, const TrainOptions& opt) {
    cfg.validate();
    stop_requested = false;
    configure_torch_backend();
    const int threads = opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    at::set_num_threads(threads);
    const torch::Device device(opt.device);
    if (device.is_cuda() && !torch::cuda::is_available()) throw Error("--device cuda: this LibTorch has no CUDA device");

    if (cfg.batch_size % opt.world_size != 0)
        throw Error("batch_size " + std::to_string(cfg.batch_size) + " does not split over " +
                    std::to_string(opt.world_size) + " ranks");
    const bool writer = opt.rank == 0;  // rank 0 writes logs, checkpoints, plots and the resume state
    std::optional<DataParallel> dp;
    if (opt.world_size > 1) {
        dp.emplace(opt.world_size, opt.rank, opt.master);
        spdlog::info("rank {} of {} joined at {}", opt.rank, opt.world_size, opt.master);
    }
    const int64_t shard = cfg.batch_size / opt.world_size, shard_begin = opt.rank * shard;
    const fs::path out(opt.out_dir), resume_dir = out / "resume", ckpt_dir = out / "checkpoints";
    fs::create_directories(ckpt_dir);
    const std::string log_path = (out / "train_log.jsonl").string(), plot_path = (out / "loss.png").string();

    // data, decoded once; images only when some stage reads them
    bool need_images = false;
    for (const auto& s : cfg.stages) need_images |= cfg.stage_model(s).uses_images();
    const auto t_load = std::chrono::steady_clock::now();
    Dataset data = Dataset::load(opt.data_files, cfg.data, cfg.model, need_images);
    spdlog::info("dataset: {} tasks, {} demos, {} samples{}, loaded in {:.1f} s", data.instructions().size(),
                 data.demos().size(), data.size(), need_images ? "" : " (images not needed, not decoded)",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t_load).count());

    ResumeState rs;
    std::vector<std::string> vocab;
    Normalization norm;
    std::vector<LogRow> log;
    if (opt.resume) {
        if (!fs::exists(resume_dir / "state.json")) throw Error(opt.out_dir + ": nothing to resume (no resume/state.json)");
        const json st = json::parse(std::ifstream(resume_dir / "state.json"));
        if (st.at("variant") != cfg.variant) throw Error("resume: the run in " + opt.out_dir + " trains variant " + st.at("variant").dump());
        rs.stage = st.at("stage").get<int>(), rs.stage_step = st.at("stage_step").get<int64_t>();
        const Checkpoint ck = Checkpoint::open((resume_dir / "model.safetensors").string());
        vocab = checkpoint_vocabulary(ck);
        norm = normalization_from_json(metadata_json(ck, "normalization"));
        log = read_log(log_path, st.at("step").get<int64_t>());
        if (writer) write_log(log_path, log);
    } else {
        if (!cfg.init.empty()) {  // the policy continues: its inputs keep their meaning
            const Checkpoint init = Checkpoint::open(cfg.init);
            vocab = checkpoint_vocabulary(init);
            norm = normalization_from_json(metadata_json(init, "normalization"));
        } else {
            vocab = cfg.backbone_init.empty() ? data.build_vocabulary() : checkpoint_vocabulary(Checkpoint::open(cfg.backbone_init));
            norm = data.compute_statistics();
        }
        if (writer) fs::remove(log_path);
    }
    data.set_vocabulary(vocab);

    const auto steps = cfg.stage_steps();
    TrainResult result;
    int64_t global = 0;
    for (int k = 0; k < rs.stage; ++k) {
        global += steps[size_t(k)];
        result.stage_checkpoints.push_back((out / (cfg.stages[size_t(k)].name + ".safetensors")).string());
    }
    std::optional<TorchPolicy> previous;
    if (rs.stage > 0 && rs.stage_step == 0) {
        // resumed exactly at a stage boundary: the previous stage's final checkpoint seeds this stage
        const auto& prev_spec = cfg.stages[size_t(rs.stage - 1)];
        ModelConfig pc = cfg.stage_model(prev_spec);
        pc.vocab_size = int(vocab.size());
        previous.emplace(pc);
        load_tensors(*previous, Checkpoint::open(result.stage_checkpoints.back()));
    }

    for (int k = rs.stage; k < int(cfg.stages.size()); ++k) {
        const StageSpec& spec = cfg.stages[size_t(k)];
        const int64_t n = steps[size_t(k)];
        const bool resumed = opt.resume && k == rs.stage && rs.stage_step > 0;
        TorchPolicy model = build_stage_model(cfg, k, int(vocab.size()), previous ? &*previous : nullptr);
        if (resumed) load_tensors(model, Checkpoint::open((resume_dir / "model.safetensors").string()));
        for (auto& t : model->backbone->parameters()) t.set_requires_grad(!spec.freeze_backbone);
        model->to(device);
        torch::optim::AdamW optimizer(param_groups(model, cfg), torch::optim::AdamWOptions(cfg.lr));
        if (resumed) torch::load(optimizer, (resume_dir / "optimizer.pt").string());
        if (!resumed && opt.on_stage_start) opt.on_stage_start(spec, model);
        std::vector<torch::Tensor> trained;
        for (auto& t : model->parameters())
            if (t.requires_grad()) trained.push_back(t);
        const bool images = model->c.uses_images();

        auto save = [&](const std::string& path, int64_t step) {
            if (!writer) return;
            save_policy(model, path, norm, vocab,
                        {{"variant", cfg.variant}, {"stage", spec.name}, {"step", std::to_string(step)}});
        };
        auto save_resume = [&](int64_t stage_step, int64_t step) {
            if (!writer) return;
            fs::create_directories(resume_dir);
            save((resume_dir / "model.safetensors").string(), step);
            torch::save(optimizer, (resume_dir / "optimizer.pt.tmp").string());
            fs::rename(resume_dir / "optimizer.pt.tmp", resume_dir / "optimizer.pt");
            const json st{{"variant", cfg.variant}, {"stage", k}, {"stage_step", stage_step}, {"step", step}};
            std::ofstream(resume_dir / "state.json.tmp") << st.dump(2);
            fs::rename(resume_dir / "state.json.tmp", resume_dir / "state.json");  // written last: the state is whole
        };

        spdlog::info("stage {} '{}': conditioning {}, pose decoder {}, backbone {}, {} steps, batch {} x {} flow samples",
                     k + 1, spec.name, to_string(model->c.conditioning), to_string(model->c.pose_decoder),
                     spec.freeze_backbone ? "frozen" : "trained", n, cfg.batch_size, cfg.flow_samples_per_obs);
        Progress progress(spec.name + " (" + std::to_string(k + 1) + "/" + std::to_string(cfg.stages.size()) + ")", n,
                          resumed ? rs.stage_step : 0);
        double sum_loss = 0, sum_act = 0, sum_pose = 0;
        int window = 0;
        double timed_seconds = 0;
        int64_t timed_steps = 0;
        auto window_start = std::chrono::steady_clock::now();
        std::vector<int64_t> idx(size_t(cfg.batch_size));
        int64_t s = resumed ? rs.stage_step : 0;
        bool any_rank_stopped = false;  // a stop request seen by any rank, agreed at the last step's all-reduce
        int bad_in_a_row = 0;           // consecutive steps skipped for a non-finite loss or gradient
        const int64_t first_step = s;
        std::optional<torch::autograd::profiler::RecordProfile> profile;  // the trace is written when it closes
        for (; s < n; ++s) {
            if (!opt.profile_path.empty() && writer && k == rs.stage) {
                if (s == first_step + 3) profile.emplace(opt.profile_path);
                if (s == first_step + 3 + opt.profile_steps) profile.reset();
            }
            if ((dp ? any_rank_stopped : bool(stop_requested)) || (opt.stop_after >= 0 && global + s >= opt.stop_after))
                break;
            const auto t0 = std::chrono::steady_clock::now();
            // every step's randomness comes from (seed, stage, step): a resumed run draws what the original would
            const uint64_t step_seed = mix(mix(cfg.seed, uint64_t(k)), uint64_t(s));
            std::mt19937_64 rng(step_seed);
            std::uniform_int_distribution<int64_t> pick(0, data.size() - 1);
            for (auto& i : idx) i = pick(rng);
            // the global batch, its augmentation and its flow noise are drawn whole on every rank, so a step
            // is the same for any number of ranks; each rank then computes its shard of rows
            Batch cpu_batch = data.batch(idx, norm, images);
            if (images) cpu_batch.patches = augment_patches(cpu_batch.patches, model->c, cfg.data, rng);
            torch::manual_seed(step_seed);
            const int64_t F = cfg.flow_samples_per_obs;
            const torch::Tensor tau = torch::rand({int64_t(cfg.batch_size), F});
            const torch::Tensor eps = torch::randn({int64_t(cfg.batch_size), F, model->c.horizon, model->c.action_dim});
            const double pose_count =
                std::max(1.0, cpu_batch.goal_valid.sum().item<double>()) / double(opt.world_size);
            const Batch batch = cpu_batch.rows(shard_begin, shard_begin + shard).to(device);

            const double lr = learning_rate(cfg, s, n);
            for (auto& g : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
            const Losses losses = model->loss(batch, cfg.flow_samples_per_obs, cfg.pose_weight, spec.freeze_backbone,
                                              tau.slice(0, shard_begin, shard_begin + shard).to(device),
                                              eps.slice(0, shard_begin, shard_begin + shard).to(device),
                                              dp ? pose_count : 0.0);
            optimizer.zero_grad();
            losses.total.backward();
            // the scalars to log and the stop request travel with the gradients, averaged over the ranks
            torch::Tensor scalars = torch::tensor({losses.total.item<float>(), losses.action.item<float>(),
                                                   losses.pose.defined() ? losses.pose.item<float>() : -1.0f,
                                                   stop_requested ? 1.0f : 0.0f});
            if (dp) {
                std::vector<torch::Tensor> grads;
                for (auto& t : trained)
                    if (t.grad().defined()) grads.push_back(t.grad());
                grads.push_back(scalars);
                dp->average(grads);
                any_rank_stopped = scalars[3].item<float>() > 0;
            }
            // the norm in double: a float32 sum of squares overflows long before the gradients are unusable
            double sq = 0;
            for (const auto& t : trained)
                if (t.grad().defined()) sq += t.grad().to(torch::kFloat64).square().sum().item<double>();
            const double grad_norm = std::sqrt(sq);
            if (std::isfinite(grad_norm) && grad_norm > cfg.grad_clip)
                for (auto& t : trained)
                    if (t.grad().defined()) t.grad().mul_(cfg.grad_clip / (grad_norm + 1e-6));
            const double loss = scalars[0].item<double>(), act = scalars[1].item<double>();
            const double pose = losses.pose.defined() ? scalars[2].item<double>() : -1;
            if (std::isfinite(loss) && std::isfinite(grad_norm)) {
                optimizer.step();
                bad_in_a_row = 0;
                sum_loss += loss, sum_act += act, sum_pose += pose, ++window;
            } else {
                // one batch with a non-finite loss or gradient must not poison the weights: its update is skipped
                // (the values are the ranks' averages, so every rank skips the same step); a run that keeps
                // producing them has diverged
                std::string where;
                for (const auto& [name, t] : named_tensors(model))
                    if (t.grad().defined() && (!torch::isfinite(t.grad()).all().item<bool>() ||
                                               t.grad().abs().max().item<double>() > 1e6))
                        where += (where.empty() ? "" : ", ") + name + " (max |g| " +
                                 std::to_string(t.grad().abs().max().item<double>()) + ")";
                spdlog::warn("stage {} step {}: loss {}, gradient norm {}: update skipped (gradients over 1e6 or "
                             "non-finite, before clipping: {})",
                             spec.name, s + 1, loss, grad_norm, where.empty() ? "none" : where);
                ++result.skipped_steps;
                if (++bad_in_a_row >= 20)
                    throw Error("stage " + spec.name + " step " + std::to_string(s + 1) +
                                ": 20 steps in a row had a non-finite loss or gradient (diverged; try a lower lr)");
            }
            const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            if (s - first_step >= 2) timed_seconds += dt, ++timed_steps;  // the first steps warm up

            const int64_t done = s + 1;
            if (writer && window > 0 && (done % cfg.log_every == 0 || done == n)) {
                const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - window_start).count();
                LogRow row{spec.name, global + done, done, sum_loss / window, sum_act / window,
                           pose >= 0 ? sum_pose / window : -1, lr, window / secs, window * cfg.batch_size / secs};
                append_log(log_path, row);
                log.push_back(row);
                sum_loss = sum_act = sum_pose = 0, window = 0;
                window_start = std::chrono::steady_clock::now();
            }
            if (opt.progress && writer) {
                char m[96];
                if (pose >= 0) std::snprintf(m, sizeof m, "action %.4f pose %.4f lr %.2e", act, pose, lr);
                else std::snprintf(m, sizeof m, "action %.4f lr %.2e", act, lr);
                progress.update(done, m);
            }
            if (done % cfg.checkpoint_every == 0 && done < n) {
                save((ckpt_dir / (spec.name + "_step" + std::to_string(done) + ".safetensors")).string(), global + done);
                save_resume(done, global + done);
                if (writer) plot_losses(log, plot_path, cfg.variant);
            }
        }
        profile.reset();
        if (opt.progress && writer) progress.finish();
        if (timed_steps > 0)
            result.timing.push_back({spec.name, timed_steps, timed_seconds / double(timed_steps),
                                     double(cfg.batch_size) * double(timed_steps) / timed_seconds});
        if (s < n) {
            save_resume(s, global + s);
            if (writer) plot_losses(log, plot_path, cfg.variant);
            if (dp) dp->barrier();  // the resume state is whole before any rank returns
            spdlog::info("stopped at {} step {}; continue with --resume", spec.name, s);
            result.stopped = true;
            result.log = log;
            return result;
        }
        global += n;
        const std::string stage_path = (out / (spec.name + ".safetensors")).string();
        save(stage_path, global);
        result.stage_checkpoints.push_back(stage_path);
        // a resume after this point starts the next stage from this stage's checkpoint
        if (writer && k + 1 < int(cfg.stages.size())) {
            fs::create_directories(resume_dir);
            const json st{{"variant", cfg.variant}, {"stage", k + 1}, {"stage_step", 0}, {"step", global}};
            std::ofstream(resume_dir / "state.json.tmp") << st.dump(2);
            fs::rename(resume_dir / "state.json.tmp", resume_dir / "state.json");
        }
        if (writer) plot_losses(log, plot_path, cfg.variant);
        if (!result.timing.empty())
            spdlog::info("stage '{}' done: {:.3f} s/step, {:.1f} samples/s; wrote {}", spec.name,
                         result.timing.back().seconds_per_step, result.timing.back().samples_per_s, stage_path);
        model->to(torch::kCPU);
        previous.emplace(model);
    }
    result.final_checkpoint = (out / "model.safetensors").string();
    if (writer) {
        fs::copy_file(result.stage_checkpoints.back(), result.final_checkpoint, fs::copy_options::overwrite_existing);
        fs::remove_all(resume_dir);
    }
    if (dp) dp->barrier();  // every file is written before any rank returns
    result.log = log;
    return result;
}

}  // namespace lit::train
