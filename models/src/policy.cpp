// policy.cpp - checkpoint loading, per-request validation and preprocessing, batched inference.
#include "lit/policy.h"

#include "bf16.h"
#include "forward.h"
#include "lit/noise.h"
#include "preprocess.h"
#include "lit/quote.h"
#include "lit/tokenizer.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <sstream>

namespace lit {

using nlohmann::json;

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

json metadata_json(const Checkpoint& ck, const std::string& key) {
    auto it = ck.metadata().find(key);
    if (it == ck.metadata().end()) throw Error(ck.path() + ": __metadata__ has no '" + key + "'");
    try {
        return json::parse(it->second);
    } catch (const json::exception& e) {
        throw Error(ck.path() + ": __metadata__ '" + key + "' is not valid JSON: " + e.what());
    }
}

ModelConfig read_config(const Checkpoint& ck, size_t vocab_size) {
    try {
        ModelConfig c = config_from_json(metadata_json(ck, "config"));
        c.vocab_size = int(vocab_size);
        c.validate();
        return c;
    } catch (const Error& e) {
        throw Error(ck.path() + ": " + e.what());
    }
}

std::vector<std::string> read_vocabulary(const Checkpoint& ck) {
    const json v = metadata_json(ck, "vocabulary");
    if (!v.is_array()) throw Error(ck.path() + ": vocabulary is not a list");
    std::vector<std::string> words;
    for (const auto& w : v) {
        if (!w.is_string()) throw Error(ck.path() + ": vocabulary holds a non-string");
        words.push_back(w.get<std::string>());
    }
    return words;
}

}  // namespace

struct Policy::Impl {
    Checkpoint checkpoint;
    ModelConfig config;
    Normalization norm;
    Tokenizer tokenizer;
    Model model;
    Precision precision;

    // scratch buffers, one per concurrent caller, reused across calls
    mutable std::mutex pool_mutex;
    mutable std::vector<std::unique_ptr<Workspace>> pool;

    Impl(Checkpoint ck, std::vector<std::string> vocab, Precision p)
        : checkpoint(std::move(ck)),
          config(read_config(checkpoint, vocab.size())),
          norm(read_norm()),
          tokenizer(std::move(vocab)),
          model(config, checkpoint, p),
          precision(p) {}

    Normalization read_norm() const {
        try {
            Normalization n = normalization_from_json(metadata_json(checkpoint, "normalization"));
            n.validate(config);
            return n;
        } catch (const Error& e) {
            throw Error(checkpoint.path() + ": " + e.what());
        }
    }

    // validates one observation and turns it into model units; throws Error naming the problem.
    Prepared prepare(const Observation& obs, std::vector<std::string>* unknown_words = nullptr) const {
        const int S = config.state_dim;
        Prepared p;
        p.tokens = tokenizer.encode(obs.instruction, config.max_lang_tokens, unknown_words);
        if (p.tokens.empty()) throw Error("instruction is empty (no word in " + quote(obs.instruction) + ")");
        if (int(obs.state.size()) != S)
            throw Error("state has " + std::to_string(obs.state.size()) + " values, expected " + std::to_string(S));
        p.state = normalised_state(obs.state, "state");
        if (config.conditioning == Conditioning::stage1) {
            if (!obs.goal || int(obs.goal->size()) != S)
                throw Error("a stage1 policy needs a goal pose of " + std::to_string(S) + " values");
            p.goal = normalised_state(*obs.goal, "goal");
        }
        check_cameras(obs);
        if (config.uses_images()) {
            const int P = config.patches_per_camera();
            p.patches.resize(config.visual_tokens(), config.patch_dim());
            for (size_t c = 0; c < config.cameras.size(); ++c)
                for (const auto& img : obs.images)
                    if (img.camera == config.cameras[c])
                        image_to_patches(img, config.image_size, config.patch_size, p.patches.middleRows(c * P, P));
        }
        p.noise.resize(config.horizon, config.action_dim);
        gaussian_noise(obs.seed, p.noise.data(), p.noise.size());
        return p;
    }

    // a state-sized vector (state, goal pose) in model units; throws Error naming the first value that is not
    // finite or lies beyond max_state_deviations (policy.h)
    std::vector<float> normalised_state(const std::vector<float>& v, const char* what) const {
        std::vector<float> z(v.size());
        for (size_t i = 0; i < v.size(); ++i) {
            const std::string name = std::string(what) + "[" + std::to_string(i) + "]";
            if (!std::isfinite(v[i])) throw Error(name + " is not finite");
            z[i] = (v[i] - norm.state_mean[i]) / norm.state_std[i];
            if (!(std::abs(z[i]) <= max_state_deviations))  // also an overflow to inf
                throw Error(name + " = " + number(v[i]) + " is " + number(std::abs(z[i])) +
                            " standard deviations from the checkpoint's mean (mean " + number(norm.state_mean[i]) +
                            ", std " + number(norm.state_std[i]) + "); at most " + number(max_state_deviations) +
                            " are served (lit::max_state_deviations)");
        }
        return z;
    }
    static std::string number(float x) {
        std::ostringstream s;
        s << x;
        return s.str();
    }

    void check_cameras(const Observation& obs) const {
        for (const auto& img : obs.images) {
            int count = 0;
            for (const auto& other : obs.images) count += other.camera == img.camera;
            if (count > 1) throw Error("camera " + quote(img.camera) + " is given twice");
            if (std::find(config.cameras.begin(), config.cameras.end(), img.camera) == config.cameras.end()) {
                std::string cameras;
                for (const auto& c : config.cameras) cameras += (cameras.empty() ? "" : ", ") + c;
                throw Error("unknown camera " + quote(img.camera) + " (the model's cameras: " + cameras + ")");
            }
        }
        for (const auto& cam : config.cameras) {
            bool found = false;
            for (const auto& img : obs.images) found |= img.camera == cam;
            if (!found) throw Error("camera '" + cam + "' is missing");
        }
    }

    // request k's chunk of a batch of B in robot units: actions (B H, A) and the pose decoder's g_hat
    void unnormalise(const MatMap& actions, Workspace& ws, int k, int B, ActionChunk& r) const {
        const int H = config.horizon, A = config.action_dim, S = config.state_dim;
        r.horizon = H, r.action_dim = A;
        r.actions.resize(size_t(H) * A);
        for (int h = 0; h < H; ++h)
            for (int a = 0; a < A; ++a) r.actions[h * A + a] = actions(k * H + h, a) * norm.action_std[a] + norm.action_mean[a];
        if (config.pose_decoder != PoseDecoder::none) {
            const MatMap g = ws.goal_hat.view(B, S);
            r.goal_pose.resize(S);
            for (int s = 0; s < S; ++s) r.goal_pose[s] = g(k, s) * norm.state_std[s] + norm.state_mean[s];
        }
    }

    std::unique_ptr<Workspace> acquire() const {
        std::lock_guard lock(pool_mutex);
        if (pool.empty()) return std::make_unique<Workspace>();
        auto ws = std::move(pool.back());
        pool.pop_back();
        return ws;
    }
    void release(std::unique_ptr<Workspace> ws) const {
        std::lock_guard lock(pool_mutex);
        pool.push_back(std::move(ws));
    }
};

Policy::Policy(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Policy::~Policy() = default;

std::shared_ptr<const Policy> Policy::load(const std::string& path, const CheckpointLimits& limits,
                                           CheckpointStorage storage, Precision precision) {
    Checkpoint ck = Checkpoint::open(path, limits, storage);
    auto it = ck.metadata().find("format");
    if (it == ck.metadata().end() || it->second != "lit-serve/1")
        throw Error(path + ": __metadata__ 'format' must be 'lit-serve/1'");
    auto vocab = read_vocabulary(ck);
    try {
        return std::shared_ptr<const Policy>(new Policy(std::make_unique<Impl>(std::move(ck), std::move(vocab), precision)));
    } catch (const Error& e) {
        const std::string msg = e.what();
        throw Error(msg.rfind(path, 0) == 0 ? msg : path + ": " + msg);
    }
}

const ModelConfig& Policy::config() const { return impl_->config; }
const Normalization& Policy::normalization() const { return impl_->norm; }
Precision Policy::precision() const { return impl_->precision; }

std::string precision_unavailable(Precision p) { return p == Precision::bf16 ? bf16_unavailable() : std::string(); }
const std::vector<std::string>& Policy::vocabulary() const { return impl_->tokenizer.vocabulary(); }
const Checkpoint& Policy::checkpoint() const { return impl_->checkpoint; }
double Policy::flops_per_request(int n_lang_tokens) const { return impl_->model.flops_per_request(n_lang_tokens); }

std::string Policy::check(const Observation& obs) const {
    try {
        impl_->prepare(obs);
        return {};
    } catch (const Error& e) {
        return e.what();
    }
}

ActionChunk Policy::infer(const Observation& obs) const { return std::move(infer(std::span(&obs, 1))[0]); }

PreparedObservation Policy::prepare(const Observation& obs) const {
    PreparedObservation p;
    p.prepared_by = this;
    const auto t0 = std::chrono::steady_clock::now();
    try {
        p.input = std::make_shared<Prepared>(impl_->prepare(obs, &p.result.unknown_words));
    } catch (const Error& e) {
        p.result.status = Status::invalid_argument;
        p.result.error = e.what();
    } catch (const std::exception& e) {
        p.result.status = Status::internal;
        p.result.error = std::string("preprocessing failed: ") + e.what();
    }
    p.result.preprocess_ms = ms_since(t0);
    return p;
}

std::vector<ActionChunk> Policy::infer(std::span<const Observation> batch) const {
    std::vector<PreparedObservation> prepared;
    prepared.reserve(batch.size());
    for (const auto& obs : batch) prepared.push_back(prepare(obs));
    return infer(std::span(prepared));
}

std::vector<ActionChunk> Policy::infer(std::span<PreparedObservation> batch) const {
    std::vector<ActionChunk> results(batch.size());
    std::vector<Prepared> inputs;
    std::vector<size_t> index;  // inputs[k] answers batch[index[k]]
    inputs.reserve(batch.size());
    for (size_t i = 0; i < batch.size(); ++i) {
        results[i] = std::move(batch[i].result);
        if (!batch[i].input) continue;  // refused when prepared
        if (batch[i].prepared_by != this) {
            results[i].status = Status::internal;
            results[i].error = "observation prepared by another policy (a model swapped in between?)";
        } else {
            inputs.push_back(std::move(*batch[i].input));
            index.push_back(i);
        }
        batch[i].input.reset();
    }
    if (inputs.empty()) return results;

    const auto t0 = std::chrono::steady_clock::now();
    auto ws = impl_->acquire();
    impl_->model.encode(inputs, *ws);
    const MatMap actions = impl_->model.sample(inputs, *ws);
    const double inference_ms = ms_since(t0);
    for (size_t k = 0; k < inputs.size(); ++k) {
        ActionChunk& r = results[index[k]];
        impl_->unnormalise(actions, *ws, int(k), int(inputs.size()), r);
        r.inference_ms = inference_ms;
    }
    impl_->release(std::move(ws));
    return results;
}

AttentionReadout Policy::attention(const Observation& obs) const {
    const ModelConfig& c = impl_->config;
    if (!c.uses_images()) throw Error("the attention read-out needs a model that reads images (conditioning " +
                                      to_string(c.conditioning) + " reads none)");
    AttentionReadout out;
    const Prepared p = impl_->prepare(obs, &out.chunk.unknown_words);
    Workspace ws;
    AttentionProbe probe;
    ws.probe = &probe;
    const auto t0 = std::chrono::steady_clock::now();
    impl_->model.encode(std::span(&p, 1), ws);
    impl_->unnormalise(impl_->model.sample(std::span(&p, 1), ws), ws, 0, 1, out.chunk);
    out.chunk.inference_ms = ms_since(t0);

    // the rows of C_l in the order build_conditioning gathers them
    using Row = AttentionReadout::Row;
    const int T = int(p.tokens.size()), K = c.uses_interface() ? c.n_latents : 0, V = c.visual_tokens();
    auto add = [&](Row kind, int n) { out.condition_rows.insert(out.condition_rows.end(), size_t(n), kind); };
    switch (c.conditioning) {
        case Conditioning::baseline: add(Row::language_state, T + 1), add(Row::visual, V); break;
        case Conditioning::stage1: add(Row::language_state, T + 1), add(Row::goal, c.n_goal_tokens); break;
        case Conditioning::language_state: add(Row::language_state, T + 1); break;
        case Conditioning::lit: add(Row::latent, K); break;
        case Conditioning::lit_direct_visual: add(Row::latent, K), add(Row::visual, V); break;
    }
    out.horizon = c.horizon, out.latents = K, out.visual_tokens = V;

    RowVec total = RowVec::Zero(V);
    float mass = 0;
    for (int l = 0; l < c.n_layers; ++l) {
        const RowMat& act = probe.action_to_condition[size_t(l)];  // (H, C)
        out.action_to_condition.emplace_back(act.data(), act.data() + act.size());
        if (K > 0) {
            const RowMat& lat = probe.latent_to_visual[size_t(l)];  // (K, V)
            out.latent_to_visual.emplace_back(lat.data(), lat.data() + lat.size());
        }
        const RowVec per_row = act.colwise().mean();  // (C): the mean action row
        RowVec routed = RowVec::Zero(V);
        for (int r = 0, k = 0, v = 0; r < int(per_row.size()); ++r) {
            if (out.condition_rows[size_t(r)] == Row::latent) routed += per_row(r) * probe.latent_to_visual[size_t(l)].row(k++);
            if (out.condition_rows[size_t(r)] == Row::visual) routed(v++) += per_row(r);
        }
        total += routed;
        mass += routed.sum();
    }
    out.visual_mass = mass / float(c.n_layers);
    total /= total.sum();
    out.visual.assign(total.data(), total.data() + V);
    return out;
}

}  // namespace lit
