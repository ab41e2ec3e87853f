// pretrain.h - vision-language pretraining of the backbone on `lit-sim pretrain-data` scenes (docs/pretraining.md).
//
//   PretrainData train = PretrainData::load("data/pretrain/train_a.hdf5", ...);
//   PretrainResult r = run_pretraining(cfg, {train files}, {held-out files}, options);
//   // r.checkpoint: a `baseline` policy checkpoint whose backbone.* tensors (and vocabulary) are the pretrained
//   // backbone; every variant loads them with `backbone_init: <checkpoint>`.
//
// The backbone reads the question as its instruction and the two cameras; its state row stays blank (the
// normalised mean state) for every question, so the answers must come from the images. A head - one learned query attending to the final layer's
// rows, then an MLP - answers: logits over the answer words and a 3-D position (normalised per axis); for the
// position questions a linear scorer on each agentview token also points at the token that holds the target
// (cross-entropy over the tokens). The head is pretraining's alone and is not part of the checkpoint the
// policies load.
#pragma once

#include "model.h"
#include "train_config.h"
#include "trainer.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace lit::train {

struct PretrainQuestion {
    int scene = 0, objective = 0;
    std::string text;
    int answer = -1;                 // index into answers; -1: a position question
    std::array<float, 3> target{};   // metres
    std::array<float, 2> point{-1.f, -1.f};  // agentview (column, row) fractions of the target; -1: none
    // a classification question's referents (colour's object, exists' object when one has the look, left_of's
    // first and second object): point is the first's pixel, point_b the second's; -1: none
    std::array<float, 2> point_b{-1.f, -1.f};
};

// one object's projected points on the agentview image (lit-sim's Footprint): colour and kind as 1-based class
// ids (0 is "nothing here"), points as (column, row) fractions.
struct PretrainFootprint {
    int colour = 0, kind = 0;
    std::vector<std::array<float, 2>> uv;
};

// scenes (patch pixels, states), questions and object footprints of one or more pretrain-data files, decoded once
// into memory.
class PretrainData {
public:
    static PretrainData load(const std::vector<std::string>& files, const ModelConfig& model);
    std::vector<std::string> objectives, answers, instructions, kinds, colours;  // kinds, colours: of the footprints
    std::vector<PretrainQuestion> questions;
    std::vector<std::vector<PretrainFootprint>> footprints;  // per scene; empty when the files predate them
    std::vector<uint8_t> pixels;  // (scenes, n_cam P, patch_dim)
    std::vector<float> states;    // (scenes, S) raw
    int64_t scenes = 0;
    // "<unk>", then the sorted words of every question and every task instruction
    std::vector<std::string> vocabulary() const;
};

// how the head answers the classification questions (docs/pretraining.md, "The head and the loss")
enum class AnswerFrom {
    pooled,   // one learned query attends to the final layer's rows, an MLP answers from what it pools
    pointed,  // the MLP also reads the agentview rows the two pointers point at and where they point; the
              // classification questions point at their referents too
};
AnswerFrom answer_from_name(const std::string& name);  // "pooled", "pointed"; throws on anything else

struct PretrainHeadImpl : torch::nn::Module {
    PretrainHeadImpl(const ModelConfig& c, int n_answers, int n_colours, int n_kinds, AnswerFrom from = AnswerFrom::pooled);
    // final-layer rows (B, n, d) with their key bias (B, 1, 1, n), the agentview's rows (B, P, d) and the two
    // pointers' logits over them (B, P) -> (B, n_answers + 3)
    torch::Tensor forward(const torch::Tensor& rows, const torch::Tensor& key_bias, const torch::Tensor& agentview_rows,
                          const torch::Tensor& point, const torch::Tensor& point_b);
    // the agentview's final-layer visual rows (B, P, d) -> a logit per token (B, P): which one holds the target
    // (the first referent); point_b_logits: which one holds left_of's second object
    torch::Tensor point_logits(const torch::Tensor& agentview_rows);
    torch::Tensor point_b_logits(const torch::Tensor& agentview_rows);
    // the same rows -> per token, logits over "nothing" + colours (B, P, 1 + n_colours) and "nothing" + kinds
    std::pair<torch::Tensor, torch::Tensor> here_logits(const torch::Tensor& agentview_rows);
    int n_heads, grid;
    AnswerFrom from;
    torch::Tensor query;  // (1, 1, d)
    torch::nn::LayerNorm ln{nullptr}, ln_point{nullptr}, ln_here{nullptr};
    CrossAttention pool{nullptr};
    Mlp mlp{nullptr};
    torch::nn::Linear point{nullptr}, point_b{nullptr}, here_colour{nullptr}, here_kind{nullptr};
};
TORCH_MODULE(PretrainHead);

struct PretrainOptions {
    std::string out_dir, device = "cpu";
    int threads = 0;
    bool resume = false;
    int64_t stop_after = -1;  // stop after this step, resumable
    bool progress = true;
    int eval_every = 500;     // steps per held-out evaluation (logged)
    // weight of the regressed metres in the loss; pointing and the answers weigh 1
    double position_weight = 1.0;
    AnswerFrom answer_from = AnswerFrom::pooled;
    // the gates' control: the backbone stays at its random initialisation and only the head learns, so the report
    // says what a head alone reads from an untrained backbone (configs/eval/protocol.md)
    bool freeze_backbone = false;
    // more held-out sets for the final report, by name (e.g. the tasks' layouts under one perturbation)
    std::vector<std::pair<std::string, std::string>> report_sets;
};

struct PretrainResult {
    std::string checkpoint;  // out_dir/backbone.safetensors (empty when stopped)
    nlohmann::json report;   // held-out accuracy / error per objective, against chance; cost
    bool stopped = false;
};

// per objective on `data`: accuracy (classification) or mean error in cm and pointing accuracy (positions), with
// the chance level of the best constant answer on `data` itself (its most frequent answer, mean position, most
// frequent token). `train` gives the position normalisation.
nlohmann::json evaluate_pretraining(TorchPolicy& policy, PretrainHead& head, const PretrainData& data,
                                    const PretrainData& train, const std::vector<std::string>& vocabulary,
                                    const torch::Device& device);

PretrainResult run_pretraining(const TrainConfig& cfg, const std::vector<std::string>& train_files,
                               const std::vector<std::string>& heldout_files, const PretrainOptions& options);

}  // namespace lit::train
