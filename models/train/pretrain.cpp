// pretrain.cpp - data, head, loop and held-out report of backbone pretraining (pretrain.h).
#include "pretrain.h"

#include "dataset.h"
#include "lit/tokenizer.h"

#include "lit/checkpoint.h"

#include <H5Cpp.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <thread>

namespace lit::train {

namespace fs = std::filesystem;
using nlohmann::json;
using torch::Tensor;

namespace {

std::string read_attr(const H5::H5File& f, const std::string& name) {
    const H5::Attribute a = f.openGroup("/").openAttribute(name);
    std::string s;
    a.read(a.getStrType(), s);
    return s;
}

std::vector<hsize_t> dims_of(const H5::DataSet& ds) {
    const H5::DataSpace space = ds.getSpace();
    std::vector<hsize_t> d(size_t(space.getSimpleExtentNdims()));
    space.getSimpleExtentDims(d.data());
    return d;
}

// position targets are normalised per axis with the training questions' statistics
struct TargetScale {
    std::array<float, 3> mean{}, std{};
    explicit TargetScale(const PretrainData& d) {
        std::array<double, 3> sum{}, sq{};
        int n = 0;
        for (const auto& q : d.questions)
            if (q.answer < 0) {
                ++n;
                for (int k = 0; k < 3; ++k) sum[k] += q.target[k], sq[k] += double(q.target[k]) * q.target[k];
            }
        for (int k = 0; k < 3; ++k) {
            mean[k] = n ? float(sum[k] / n) : 0.f;
            std[k] = n ? float(std::max(1e-3, std::sqrt(std::max(0.0, sq[k] / n - mean[k] * double(mean[k]))))) : 1.f;
        }
    }
};

struct QuestionBatch {
    Batch batch;
    Tensor answer;        // (B) int64, -1 for position questions
    Tensor target;        // (B, 3) normalised
    Tensor is_position;   // (B) bool
    Tensor point;         // (B) int64: the agentview token holding the target (the first referent), -1 for none
    Tensor point_b;       // (B) int64: the token holding left_of's second object, -1 for none
    Tensor here_colour, here_kind;  // (B, P) int64: what covers each agentview token, 0 nothing; undefined without footprints
};

// the agentview token (row-major, grid x grid) holding a (column, row) fraction
int64_t token_at(const std::array<float, 2>& uv, int grid) {
    return int64_t(std::min(grid - 1, int(uv[1] * float(grid))) * grid + std::min(grid - 1, int(uv[0] * float(grid))));
}

// each token of a grid x grid agentview takes the object most of whose points fall in it (the first on a tie),
// or 0: colour and kind class ids, (grid^2) each
void label_tokens(const std::vector<PretrainFootprint>& objects, int grid, int64_t* colour, int64_t* kind) {
    const int P = grid * grid;
    std::vector<int> best(size_t(P), 0);
    std::fill_n(colour, P, 0), std::fill_n(kind, P, 0);
    std::vector<int> hits(static_cast<size_t>(P));
    for (const PretrainFootprint& o : objects) {
        std::fill(hits.begin(), hits.end(), 0);
        for (const auto& uv : o.uv) ++hits[size_t(token_at(uv, grid))];
        for (int t = 0; t < P; ++t)
            if (hits[size_t(t)] > best[size_t(t)]) best[size_t(t)] = hits[size_t(t)], colour[t] = o.colour, kind[t] = o.kind;
    }
}

QuestionBatch make_batch(const PretrainData& d, std::span<const int64_t> ids, const Tokenizer& tok,
                         const ModelConfig& m, const TargetScale& scale) {
    const int64_t B = int64_t(ids.size());
    std::vector<std::vector<int>> tokens;
    size_t T = 1;
    for (int64_t i : ids) {
        tokens.push_back(tok.encode(d.questions[size_t(i)].text, m.max_lang_tokens));
        T = std::max(T, tokens.back().size());
    }
    QuestionBatch qb;
    Batch& b = qb.batch;
    b.tokens = torch::zeros({B, int64_t(T)}, torch::kInt64);
    b.lang_mask = torch::zeros({B, int64_t(T)}, torch::kBool);
    b.state = torch::zeros({B, m.state_dim});
    qb.answer = torch::full({B}, -1, torch::kInt64);
    qb.target = torch::zeros({B, 3});
    qb.is_position = torch::zeros({B}, torch::kBool);
    qb.point = torch::full({B}, -1, torch::kInt64);
    qb.point_b = torch::full({B}, -1, torch::kInt64);
    const int grid = m.image_size / m.patch_size;
    if (!d.footprints.empty()) {
        qb.here_colour = torch::empty({B, int64_t(grid) * grid}, torch::kInt64);
        qb.here_kind = torch::empty({B, int64_t(grid) * grid}, torch::kInt64);
        for (int64_t i = 0; i < B; ++i)
            label_tokens(d.footprints[size_t(d.questions[size_t(ids[size_t(i)])].scene)], grid,
                         qb.here_colour[i].data_ptr<int64_t>(), qb.here_kind[i].data_ptr<int64_t>());
    }
    const size_t frame = size_t(m.visual_tokens()) * m.patch_dim();
    Tensor pixels = torch::empty({B, m.visual_tokens(), m.patch_dim()}, torch::kUInt8);
    auto tk = b.tokens.accessor<int64_t, 2>();
    auto mk = b.lang_mask.accessor<bool, 2>();
    for (int64_t i = 0; i < B; ++i) {
        const PretrainQuestion& q = d.questions[size_t(ids[size_t(i)])];
        for (size_t k = 0; k < tokens[size_t(i)].size(); ++k) tk[i][int64_t(k)] = tokens[size_t(i)][k], mk[i][int64_t(k)] = true;
        // the state row stays blank (zero: the mean state) for every question: the gripper pose would give its
        // own question away, and a scene's exact state would let the backbone memorise scenes instead of seeing
        // them (with the state given, 200 scenes were learnt by heart through it while the gripper question,
        // state hidden, stayed at chance)
        std::copy_n(d.pixels.data() + size_t(q.scene) * frame, frame, pixels.data_ptr<uint8_t>() + i * frame);
        qb.answer[i] = q.answer;
        qb.is_position[i] = q.answer < 0;
        if (q.point[0] >= 0) qb.point[i] = token_at(q.point, grid);
        if (q.point_b[0] >= 0) qb.point_b[i] = token_at(q.point_b, grid);
        for (int k = 0; k < 3; ++k) qb.target[i][k] = (q.target[size_t(k)] - scale.mean[size_t(k)]) / scale.std[size_t(k)];
    }
    b.patches = pixels.to(torch::kFloat32).div_(127.5f).sub_(1.0f);  // as the engine does
    return qb;
}

// the head's outputs on a batch: answers and positions (B, n_answers + 3), the two pointers' logits (B, P), what
// is at each agentview token (B, P, 1 + colours), (B, P, 1 + kinds)
struct Answers {
    Tensor out, point, point_b, here_colour, here_kind;
};
Answers answer(TorchPolicy& p, PretrainHead& head, const Batch& b) {
    const Encoded e = p->backbone->forward(b, true);
    const Tensor rows = torch::cat({e.sem.back(), e.vis.back()}, 1);
    const Tensor vis_bias = torch::zeros({rows.size(0), 1, 1, e.vis.back().size(1)}, rows.options());
    // agentview is the first camera: its P rows lead the visual rows
    const Tensor agentview = e.vis.back().slice(1, 0, p->c.patches_per_camera());
    auto [colour, kind] = head->here_logits(agentview);
    const Tensor point = head->point_logits(agentview), point_b = head->point_b_logits(agentview);
    return {head->forward(rows, torch::cat({e.sem_bias, vis_bias}, -1), agentview, point, point_b), point, point_b, colour, kind};
}

struct Loss {
    Tensor total, answer, position, point, here;
};

Loss loss_of(const Answers& a, const QuestionBatch& qb, int n_answers, double position_weight, AnswerFrom from) {
    const Tensor& out = a.out;
    Loss l;
    const Tensor cls = qb.is_position.logical_not();
    const auto zero = torch::zeros({}, out.options());
    l.answer = cls.any().item<bool>()
                   ? torch::nn::functional::cross_entropy(out.index({cls}).slice(1, 0, n_answers), qb.answer.index({cls}))
                   : zero;
    l.position = qb.is_position.any().item<bool>()
                     ? (out.index({qb.is_position}).slice(1, n_answers) - qb.target.index({qb.is_position})).pow(2).sum(1).mean()
                     : zero;
    // the pooled head points for the position questions only; the pointed one at every referent
    auto pointing = [&](const Tensor& logits, const Tensor& target) {
        const Tensor pointed = from == AnswerFrom::pointed ? target >= 0 : (target >= 0).logical_and(qb.is_position);
        return pointed.any().item<bool>() ? torch::nn::functional::cross_entropy(logits.index({pointed}), target.index({pointed})) : zero;
    };
    l.point = pointing(a.point, qb.point) + pointing(a.point_b, qb.point_b);
    // every token of every scene: dense, so the visual rows learn colour and kind wherever an object lies
    auto dense = [](const Tensor& logits, const Tensor& target) {
        return torch::nn::functional::cross_entropy(logits.reshape({-1, logits.size(-1)}), target.reshape({-1}));
    };
    l.here = qb.here_colour.defined() ? dense(a.here_colour, qb.here_colour) + dense(a.here_kind, qb.here_kind) : zero;
    l.total = l.answer + position_weight * l.position + l.point + l.here;
    return l;
}

}  // namespace

PretrainData PretrainData::load(const std::vector<std::string>& files, const ModelConfig& m) {
    if (files.empty()) throw Error("pretrain: no data file");
    PretrainData d;
    H5::Exception::dontPrint();
    for (const std::string& path : files) {
        try {
            H5::H5File f(path, H5F_ACC_RDONLY);
            const auto objectives = json::parse(read_attr(f, "objectives")).get<std::vector<std::string>>();
            const auto answers = json::parse(read_attr(f, "answers")).get<std::vector<std::string>>();
            if (d.objectives.empty()) d.objectives = objectives, d.answers = answers;
            if (objectives != d.objectives || answers != d.answers)
                throw Error(path + ": its objectives or answer words differ from " + files[0] + "'s");
            d.instructions = json::parse(read_attr(f, "instructions")).get<std::vector<std::string>>();
            const bool has_footprints = f.nameExists("footprints");
            if (path != files[0] && has_footprints != !d.footprints.empty())
                throw Error(path + ": has footprints where " + files[0] + " has none, or the reverse (regenerate with one lit-sim)");
            const H5::DataSet text = f.openDataSet("questions");
            std::string js(size_t(dims_of(text).at(0)), '\0');
            text.read(js.data(), H5::PredType::NATIVE_UINT8);
            const H5::DataSet state = f.openDataSet("state");
            const auto sd = dims_of(state);
            if (sd.size() != 2 || int(sd[1]) != m.state_dim) throw Error(path + ": state is not (N, " + std::to_string(m.state_dim) + ")");
            const int64_t n = int64_t(sd[0]), first = d.scenes;
            std::vector<float> st(size_t(n) * sd[1]);
            state.read(st.data(), H5::PredType::NATIVE_FLOAT);
            d.states.insert(d.states.end(), st.begin(), st.end());
            const size_t frame = size_t(m.visual_tokens()) * m.patch_dim(), cam_frame = frame / m.cameras.size();
            d.pixels.resize((size_t(first) + size_t(n)) * frame);
            for (size_t c = 0; c < m.cameras.size(); ++c) {
                const H5::DataSet img = f.openDataSet(m.cameras[c]);
                const auto id = dims_of(img);
                if (id.size() != 4 || id[0] != sd[0] || id[3] != 3) throw Error(path + ": " + m.cameras[c] + " is not (N, h, w, 3)");
                std::vector<uint8_t> raw(size_t(n) * id[1] * id[2] * 3);
                img.read(raw.data(), H5::PredType::NATIVE_UINT8);
                for (int64_t i = 0; i < n; ++i)
                    image_to_patch_pixels(raw.data() + size_t(i) * id[1] * id[2] * 3, int(id[1]), int(id[2]), m, false,
                                          d.pixels.data() + size_t(first + i) * frame + c * cam_frame);
            }
            for (const auto& q : json::parse(js)) {
                PretrainQuestion pq;
                pq.scene = int(first + q["scene"].get<int64_t>());
                const auto o = std::find(objectives.begin(), objectives.end(), q["objective"].get<std::string>());
                if (o == objectives.end() || q["scene"].get<int64_t>() >= n) throw Error(path + ": a question names an unknown objective or scene");
                pq.objective = int(o - objectives.begin());
                pq.text = q["text"];
                pq.answer = q["answer"];
                if (pq.answer >= int(answers.size())) throw Error(path + ": an answer index is out of range");
                pq.target = q["target"].get<std::array<float, 3>>();
                pq.point = q.value("point", std::array<float, 2>{-1.f, -1.f});
                pq.point_b = q.value("point_b", std::array<float, 2>{-1.f, -1.f});
                d.questions.push_back(pq);
            }
            if (has_footprints) {
                const auto kinds = json::parse(read_attr(f, "kinds")).get<std::vector<std::string>>();
                const auto colours = json::parse(read_attr(f, "colours")).get<std::vector<std::string>>();
                if (d.kinds.empty()) d.kinds = kinds, d.colours = colours;
                if (kinds != d.kinds || colours != d.colours) throw Error(path + ": its kinds or colours differ from " + files[0] + "'s");
                const H5::DataSet fp = f.openDataSet("footprints");
                std::string fj(size_t(dims_of(fp).at(0)), '\0');
                fp.read(fj.data(), H5::PredType::NATIVE_UINT8);
                const json scenes_fp = json::parse(fj);
                if (int64_t(scenes_fp.size()) != n) throw Error(path + ": footprints for " + std::to_string(scenes_fp.size()) + " of " + std::to_string(n) + " scenes");
                for (const auto& objects : scenes_fp) {
                    std::vector<PretrainFootprint> v;
                    for (const auto& o : objects) {
                        // 1-based class ids: 0 is "nothing here"
                        const int colour = o["colour"].get<int>() + 1, kind = o["kind"].get<int>() + 1;
                        if (colour < 1 || colour > int(colours.size()) || kind < 1 || kind > int(kinds.size()))
                            throw Error(path + ": a footprint's colour or kind is out of range");
                        v.push_back({colour, kind, o["uv"].get<std::vector<std::array<float, 2>>>()});
                    }
                    d.footprints.push_back(std::move(v));
                }
            }
            d.scenes += n;
        } catch (const H5::Exception& e) {
            throw Error(path + ": not a pretrain-data file (" + e.getDetailMsg() + ")");
        } catch (const json::exception& e) {
            throw Error(path + ": malformed questions (" + std::string(e.what()) + ")");
        }
    }
    return d;
}

std::vector<std::string> PretrainData::vocabulary() const {
    std::set<std::string> words;
    for (const auto& q : questions)
        for (auto& w : Tokenizer::words(q.text)) words.insert(w);
    for (const auto& s : instructions)
        for (auto& w : Tokenizer::words(s)) words.insert(w);
    words.erase("<unk>");
    std::vector<std::string> v = {"<unk>"};
    v.insert(v.end(), words.begin(), words.end());
    return v;
}

AnswerFrom answer_from_name(const std::string& name) {
    if (name == "pooled") return AnswerFrom::pooled;
    if (name == "pointed") return AnswerFrom::pointed;
    throw Error("pretrain: --answer-from is pooled or pointed, not " + name);
}

PretrainHeadImpl::PretrainHeadImpl(const ModelConfig& c, int n_answers, int n_colours, int n_kinds, AnswerFrom from)
    : n_heads(c.n_heads), grid(c.image_size / c.patch_size), from(from) {
    query = register_parameter("query", torch::randn({1, 1, c.d_model}) * 0.02);
    ln = register_module("ln", torch::nn::LayerNorm(torch::nn::LayerNormOptions({c.d_model})));
    pool = register_module("pool", CrossAttention(c.d_model));
    // pointed: the pooled row, then per pointer the row it reads and where it points (column, row)
    const int64_t in = from == AnswerFrom::pointed ? 3 * c.d_model + 4 : c.d_model;
    mlp = register_module("mlp", Mlp(in, c.d_model * c.mlp_ratio, n_answers + 3));
    ln_point = register_module("ln_point", torch::nn::LayerNorm(torch::nn::LayerNormOptions({c.d_model})));
    point = register_module("point", torch::nn::Linear(c.d_model, 1));
    point_b = register_module("point_b", torch::nn::Linear(c.d_model, 1));
    ln_here = register_module("ln_here", torch::nn::LayerNorm(torch::nn::LayerNormOptions({c.d_model})));
    here_colour = register_module("here_colour", torch::nn::Linear(c.d_model, 1 + n_colours));
    here_kind = register_module("here_kind", torch::nn::Linear(c.d_model, 1 + n_kinds));
}

Tensor PretrainHeadImpl::point_logits(const Tensor& rows) { return point(ln_point(rows)).squeeze(-1); }
Tensor PretrainHeadImpl::point_b_logits(const Tensor& rows) { return point_b(ln_point(rows)).squeeze(-1); }

std::pair<Tensor, Tensor> PretrainHeadImpl::here_logits(const Tensor& rows) {
    const Tensor x = ln_here(rows);
    return {here_colour(x), here_kind(x)};
}

Tensor PretrainHeadImpl::forward(const Tensor& rows, const Tensor& key_bias, const Tensor& agentview_rows,
                                 const Tensor& point_logits, const Tensor& point_b_logits) {
    const Tensor q = query.expand({rows.size(0), 1, query.size(2)});
    const Tensor pooled = pool->forward(q, pool->kv(ln(rows)), key_bias, n_heads).squeeze(1);  // (B, d)
    if (from == AnswerFrom::pooled) return mlp->forward(pooled);
    // token t sits at column t % grid, row t / grid, both scaled to [-1, 1]
    const Tensor t = torch::arange(int64_t(grid) * grid, agentview_rows.options());
    const Tensor xy = torch::stack({torch::remainder(t, grid), torch::floor(t / grid)}, 1) * (2.0 / std::max(1, grid - 1)) - 1.0;  // (P, 2)
    const Tensor x = ln(agentview_rows);
    // softmax(logits) (B, P) @ rows (B, P, d) -> the row pointed at (B, d); @ xy (P, 2) -> where (B, 2)
    auto read = [&](const Tensor& logits) {
        const Tensor w = logits.softmax(-1);
        return torch::cat({torch::bmm(w.unsqueeze(1), x).squeeze(1), w.matmul(xy)}, 1);
    };
    return mlp->forward(torch::cat({pooled, read(point_logits), read(point_b_logits)}, 1));
}

json evaluate_pretraining(TorchPolicy& p, PretrainHead& head, const PretrainData& data, const PretrainData& train,
                          const std::vector<std::string>& vocabulary, const torch::Device& device) {
    torch::NoGradGuard no_grad;
    p->eval();
    head->eval();
    const Tokenizer tok(vocabulary);
    const TargetScale scale(train);
    const int n_answers = int(data.answers.size());
    const size_t n_obj = data.objectives.size();
    // answers per objective, truth -> guess: says which mistakes a below-the-gate accuracy is made of
    std::vector<std::map<std::string, std::map<std::string, int>>> confusion(n_obj);
    std::vector<double> correct(n_obj), error_cm(n_obj), chance_correct(n_obj), chance_cm(n_obj), pointed_right(n_obj),
        chance_pointed(n_obj);
    std::vector<int> count(n_obj), pointed(n_obj);
    // a classification's referents (colour's object, left_of's two): how often the pointers find them
    std::vector<int> referents(n_obj), referents_found(n_obj);
    // chance: the best constant answer on the evaluated set itself - its most frequent answer per objective, its
    // mean position, its most frequent target token (a bound no input-blind model can beat)
    std::vector<std::map<int, int>> freq(n_obj);
    std::vector<std::array<double, 3>> mean_pos(n_obj);
    std::vector<int> n_pos(n_obj);
    for (const auto& q : data.questions) {
        if (q.answer >= 0) ++freq[size_t(q.objective)][q.answer];
        else {
            ++n_pos[size_t(q.objective)];
            for (int k = 0; k < 3; ++k) mean_pos[size_t(q.objective)][size_t(k)] += q.target[size_t(k)];
        }
    }
    std::vector<std::map<int64_t, int>> point_freq(n_obj);
    for (int64_t begin = 0; begin < int64_t(data.questions.size()); begin += 4096) {
        std::vector<int64_t> ids;
        for (int64_t i = begin; i < std::min<int64_t>(begin + 4096, int64_t(data.questions.size())); ++i)
            if (data.questions[size_t(i)].answer < 0) ids.push_back(i);
        if (ids.empty()) continue;
        const Tensor pt = make_batch(data, ids, tok, p->c, scale).point;
        for (size_t i = 0; i < ids.size(); ++i)
            if (pt[int64_t(i)].item<int64_t>() >= 0) ++point_freq[size_t(data.questions[size_t(ids[i])].objective)][pt[int64_t(i)].item<int64_t>()];
    }
    std::vector<int64_t> point_majority(n_obj, -1);
    for (size_t o = 0; o < n_obj; ++o)
        for (const auto& [t, n] : point_freq[o])
            if (point_majority[o] < 0 || n > point_freq[o][point_majority[o]]) point_majority[o] = t;
    std::vector<int> majority(n_obj, -1);
    for (size_t o = 0; o < n_obj; ++o) {
        int best = -1;
        for (const auto& [a, n] : freq[o])
            if (best < 0 || n > freq[o][best]) best = a;
        majority[o] = best;
        for (auto& v : mean_pos[o]) v /= std::max(1, n_pos[o]);
    }
    // what is here: every agentview token an object covers, once per scene, against the most frequent class
    std::vector<bool> scene_seen(size_t(data.scenes), false);
    std::map<int64_t, int> colour_freq, kind_freq;
    int64_t here_tokens = 0, here_colour_right = 0, here_kind_right = 0;
    constexpr int64_t chunk = 256;
    for (int64_t begin = 0; begin < int64_t(data.questions.size()); begin += chunk) {
        std::vector<int64_t> ids;
        for (int64_t i = begin; i < std::min<int64_t>(begin + chunk, int64_t(data.questions.size())); ++i) ids.push_back(i);
        const QuestionBatch qb = make_batch(data, ids, tok, p->c, scale);
        const Answers a = answer(p, head, qb.batch.to(device));
        const Tensor out = a.out.to(torch::kCPU), point_guess = a.point.argmax(1).to(torch::kCPU),
                     point_b_guess = a.point_b.argmax(1).to(torch::kCPU);
        const Tensor guess = out.slice(1, 0, n_answers).argmax(1);
        if (qb.here_colour.defined()) {
            const Tensor colour_guess = a.here_colour.argmax(-1).to(torch::kCPU), kind_guess = a.here_kind.argmax(-1).to(torch::kCPU);
            for (size_t i = 0; i < ids.size(); ++i) {
                const int scene = data.questions[size_t(ids[i])].scene;
                if (scene_seen[size_t(scene)]) continue;
                scene_seen[size_t(scene)] = true;
                for (int64_t t = 0; t < qb.here_colour.size(1); ++t) {
                    const int64_t colour = qb.here_colour[int64_t(i)][t].item<int64_t>(), kind = qb.here_kind[int64_t(i)][t].item<int64_t>();
                    if (colour == 0) continue;
                    ++here_tokens, ++colour_freq[colour], ++kind_freq[kind];
                    here_colour_right += colour_guess[int64_t(i)][t].item<int64_t>() == colour;
                    here_kind_right += kind_guess[int64_t(i)][t].item<int64_t>() == kind;
                }
            }
        }
        for (size_t i = 0; i < ids.size(); ++i) {
            const PretrainQuestion& q = data.questions[size_t(ids[i])];
            const size_t o = size_t(q.objective);
            ++count[o];
            if (q.answer >= 0) {
                correct[o] += guess[int64_t(i)].item<int64_t>() == q.answer;
                ++confusion[o][data.answers[size_t(q.answer)]][data.answers[size_t(guess[int64_t(i)].item<int64_t>())]];
                chance_correct[o] += majority[o] == q.answer;
                for (const auto& [target, guessed] : {std::pair{qb.point, point_guess}, std::pair{qb.point_b, point_b_guess}}) {
                    const int64_t token = target[int64_t(i)].item<int64_t>();
                    if (token < 0) continue;
                    ++referents[o];
                    referents_found[o] += guessed[int64_t(i)].item<int64_t>() == token;
                }
            } else {
                double e = 0, c = 0;
                for (int k = 0; k < 3; ++k) {
                    const double pred = out[int64_t(i)][n_answers + k].item<float>() * scale.std[size_t(k)] + scale.mean[size_t(k)];
                    e += (pred - q.target[size_t(k)]) * (pred - q.target[size_t(k)]);
                    c += (mean_pos[o][size_t(k)] - q.target[size_t(k)]) * (mean_pos[o][size_t(k)] - q.target[size_t(k)]);
                }
                error_cm[o] += 100 * std::sqrt(e);
                chance_cm[o] += 100 * std::sqrt(c);
                const int64_t target_token = qb.point[int64_t(i)].item<int64_t>();
                if (target_token >= 0) {
                    ++pointed[o];
                    pointed_right[o] += point_guess[int64_t(i)].item<int64_t>() == target_token;
                    chance_pointed[o] += point_majority[o] == target_token;
                }
            }
        }
    }
    p->train();
    head->train();
    json r = json::object();
    for (size_t o = 0; o < n_obj; ++o) {
        if (!count[o]) continue;
        const bool position = n_pos[o] > 0;
        r[data.objectives[o]] = position ? json{{"questions", count[o]}, {"error_cm", error_cm[o] / count[o]},
                                                {"chance_error_cm", chance_cm[o] / count[o]},
                                                {"pointed", pointed[o]},
                                                {"pointing_accuracy", pointed[o] ? pointed_right[o] / pointed[o] : 0.0},
                                                {"chance_pointing_accuracy", pointed[o] ? chance_pointed[o] / pointed[o] : 0.0}}
                                         : json{{"questions", count[o]}, {"accuracy", correct[o] / count[o]},
                                                {"chance_accuracy", chance_correct[o] / count[o]},
                                                {"confusion", confusion[o]}};
        if (!position && referents[o])
            r[data.objectives[o]]["referents"] = referents[o],
            r[data.objectives[o]]["referent_pointing_accuracy"] = double(referents_found[o]) / referents[o];
    }
    if (here_tokens > 0) {
        auto majority_share = [&](const std::map<int64_t, int>& f) {
            int best = 0;
            for (const auto& [c, n] : f) best = std::max(best, n);
            return double(best) / double(here_tokens);
        };
        r["here"] = {{"tokens", here_tokens}, {"colour_accuracy", double(here_colour_right) / double(here_tokens)},
                     {"chance_colour_accuracy", majority_share(colour_freq)},
                     {"kind_accuracy", double(here_kind_right) / double(here_tokens)},
                     {"chance_kind_accuracy", majority_share(kind_freq)}};
    }
    return r;
}

PretrainResult run_pretraining(const TrainConfig& cfg, const std::vector<std::string>& train_files,
                               const std::vector<std::string>& heldout_files, const PretrainOptions& opt) {
    configure_torch_backend();
    clear_stop_request();
    at::set_num_threads(opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency())));
    const torch::Device device(opt.device);
    if (device.is_cuda() && !torch::cuda::is_available()) throw Error("--device cuda: this LibTorch has no CUDA device");
    if (cfg.stages.size() != 1 || !cfg.stage_model(cfg.stages[0]).uses_images())
        throw Error("pretrain: the config needs exactly one stage whose conditioning reads the images (e.g. baseline)");
    const auto t0 = std::chrono::steady_clock::now();
    const PretrainData data = PretrainData::load(train_files, cfg.model);
    const PretrainData heldout = PretrainData::load(heldout_files, cfg.model);
    if (heldout.answers != data.answers) throw Error("pretrain: held-out data has other answer words");
    if (opt.answer_from == AnswerFrom::pointed &&
        std::none_of(data.questions.begin(), data.questions.end(), [](const PretrainQuestion& q) { return q.answer >= 0 && q.point[0] >= 0; }))
        throw Error("pretrain: --answer-from pointed needs questions that point at their referents, and no classification "
                    "question of " + train_files[0] + " does (written by an older lit-sim pretrain-data: regenerate it)");
    spdlog::info("pretrain data: {} scenes, {} questions; held out {} scenes, {} questions; loaded in {:.0f} s",
                 data.scenes, data.questions.size(), heldout.scenes, heldout.questions.size(),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());

    const std::vector<std::string> vocab = data.vocabulary();
    const Tokenizer tok(vocab);
    const TargetScale scale(data);
    Normalization norm;
    {
        const int S = cfg.model.state_dim;
        std::vector<double> sum(size_t(S), 0.0), sq(size_t(S), 0.0);
        for (int64_t i = 0; i < data.scenes; ++i)
            for (int s = 0; s < S; ++s) {
                const double v = data.states[size_t(i) * S + s];
                sum[size_t(s)] += v, sq[size_t(s)] += v * v;
            }
        for (int s = 0; s < S; ++s) {
            const double mu = sum[size_t(s)] / double(data.scenes);
            norm.state_mean.push_back(float(mu));
            norm.state_std.push_back(float(std::max(1e-4, std::sqrt(std::max(0.0, sq[size_t(s)] / double(data.scenes) - mu * mu)))));
        }
        // the checkpoint is a policy: its (untrained) expert needs action statistics, identity here
        norm.action_mean.assign(size_t(cfg.model.action_dim), 0.f);
        norm.action_std.assign(size_t(cfg.model.action_dim), 1.f);
    }
    TorchPolicy policy = build_stage_model(cfg, 0, int(vocab.size()), nullptr);
    // without footprints the dense head exists but has nothing to learn (its loss is zero)
    PretrainHead head(cfg.model, int(data.answers.size()), std::max<int>(1, int(data.colours.size())), std::max<int>(1, int(data.kinds.size())),
                      opt.answer_from);
    policy->to(device);
    head->to(device);
    // only the backbone and the head learn (the head alone for the random-backbone control); the expert's
    // parameters stay at their initialisation
    std::vector<Tensor> trained;
    for (auto& item : policy->named_parameters()) {
        if (item.key().rfind("backbone.", 0) != 0) continue;
        if (opt.freeze_backbone) item.value().set_requires_grad(false);
        else trained.push_back(item.value());
    }
    for (auto& t : head->parameters()) trained.push_back(t);
    torch::optim::AdamW optimizer(adamw_groups(trained, cfg), torch::optim::AdamWOptions(cfg.lr));

    const fs::path out(opt.out_dir), resume = out / "resume";
    fs::create_directories(resume);
    int64_t step = 0;
    double trained_s = 0;
    if (opt.resume) {
        if (!fs::exists(resume / "state.json")) throw Error(opt.out_dir + ": nothing to resume (no resume/state.json)");
        const json st = json::parse(std::ifstream(resume / "state.json"));
        step = st["step"], trained_s = st["seconds"];
        torch::serialize::InputArchive a;
        a.load_from((resume / "weights.pt").string());
        policy->load(a);
        torch::serialize::InputArchive h;
        h.load_from((resume / "head.pt").string());
        head->load(h);
        torch::load(optimizer, (resume / "optimizer.pt").string());
        spdlog::info("resumed at step {}", step);
    }
    auto save_resume = [&] {
        torch::serialize::OutputArchive a, h;
        policy->save(a);
        a.save_to((resume / "weights.pt").string());
        head->save(h);
        h.save_to((resume / "head.pt").string());
        torch::save(optimizer, (resume / "optimizer.pt").string());
        std::ofstream(resume / "state.json") << json{{"step", step}, {"seconds", trained_s}}.dump() << "\n";
    };

    std::ofstream log(out / "pretrain_log.jsonl", std::ios::app);
    std::mt19937_64 rng(cfg.seed * 7919 + uint64_t(step));
    std::uniform_int_distribution<int64_t> pick(0, int64_t(data.questions.size()) - 1);
    const int n_answers = int(data.answers.size());
    PretrainResult result;
    auto t_run = std::chrono::steady_clock::now();
    double seconds_at_start = trained_s;
    while (step < cfg.steps) {
        std::vector<int64_t> ids(size_t(cfg.batch_size));
        for (auto& i : ids) i = pick(rng);
        QuestionBatch qb = make_batch(data, ids, tok, cfg.model, scale);
        qb.batch.patches = augment_patches(qb.batch.patches, cfg.model, cfg.data, rng);
        const double lr = learning_rate(cfg, step, cfg.steps);
        for (auto& g : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
        const Answers o = answer(policy, head, qb.batch.to(device));
        auto to_device = [&](const Tensor& t) { return t.defined() ? t.to(device) : t; };
        const Loss l = loss_of(o, {qb.batch, qb.answer.to(device), qb.target.to(device), qb.is_position.to(device), qb.point.to(device),
                                   qb.point_b.to(device), to_device(qb.here_colour), to_device(qb.here_kind)},
                               n_answers, opt.position_weight, opt.answer_from);
        optimizer.zero_grad();
        l.total.backward();
        const double grad_norm = torch::nn::utils::clip_grad_norm_(trained, cfg.grad_clip);
        if (std::isfinite(l.total.item<double>()) && std::isfinite(grad_norm)) optimizer.step();
        ++step;
        trained_s = seconds_at_start + std::chrono::duration<double>(std::chrono::steady_clock::now() - t_run).count();
        if (step % cfg.log_every == 0 || step == cfg.steps) {
            json row = {{"step", step}, {"lr", lr}, {"loss", l.total.item<double>()}, {"answer_loss", l.answer.item<double>()},
                        {"position_loss", l.position.item<double>()}, {"point_loss", l.point.item<double>()},
                        {"here_loss", l.here.item<double>()}, {"grad_norm", grad_norm}, {"seconds", trained_s}};
            if (step % opt.eval_every == 0 || step == cfg.steps)
                row["heldout"] = evaluate_pretraining(policy, head, heldout, data, vocab, device);
            log << row.dump() << "\n" << std::flush;
            if (opt.progress)
                spdlog::info("pretrain step {}/{} loss {:.4f} (answers {:.4f}, positions {:.4f}, pointing {:.4f}, what is here {:.4f})",
                             step, cfg.steps, l.total.item<double>(), l.answer.item<double>(), l.position.item<double>(),
                             l.point.item<double>(), l.here.item<double>());
        }
        if (step % cfg.checkpoint_every == 0) save_resume();
        if (((opt.stop_after >= 0 && step >= opt.stop_after) || stop_is_requested()) && step < cfg.steps) {
            save_resume();
            result.stopped = true;
            return result;
        }
    }
    save_resume();
    result.report = {{"heldout", evaluate_pretraining(policy, head, heldout, data, vocab, device)},
                     {"train_scenes", data.scenes}, {"train_questions", data.questions.size()},
                     {"heldout_scenes", heldout.scenes}, {"heldout_questions", heldout.questions.size()},
                     {"steps", cfg.steps}, {"batch_size", cfg.batch_size}, {"training_seconds", trained_s},
                     {"backbone_frozen", opt.freeze_backbone},
                     {"answer_from", opt.answer_from == AnswerFrom::pointed ? "pointed" : "pooled"},
                     {"target_mean", scale.mean}, {"target_std", scale.std}};
    for (const auto& [name, file] : opt.report_sets)
        result.report["sets"][name] = evaluate_pretraining(policy, head, PretrainData::load({file}, cfg.model), data, vocab, device);
    result.checkpoint = (out / "backbone.safetensors").string();
    policy->to(torch::kCPU);
    save_policy(policy, result.checkpoint, norm, vocab,
                {{"role", "pretrained backbone (lit-train pretrain): load with backbone_init, not for serving"},
                 {"pretrain_report", result.report.dump()}});
    std::ofstream(out / "pretrain_report.json") << result.report.dump(1) << "\n";
    return result;
}

}  // namespace lit::train
