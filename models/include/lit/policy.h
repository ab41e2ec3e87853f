// lit/policy.h - load a LIT checkpoint and turn observations into action chunks.
//
//   auto policy = lit::Policy::load("models/default.safetensors");
//   lit::Observation obs{...};
//   lit::ActionChunk chunk = policy->infer(obs);          // or infer(batch) for B observations in one pass
//   // a server prepares each request on its own thread, then runs the batch:
//   std::vector<lit::PreparedObservation> batch = {policy->prepare(a), policy->prepare(b)};
//   std::vector<lit::ActionChunk> chunks = policy->infer(std::span(batch));
#pragma once

#include "lit/checkpoint.h"
#include "lit/config.h"
#include "lit/observation.h"

#include <memory>
#include <span>
#include <string>
#include <vector>

namespace lit {

struct Prepared;  // one observation in the model's units (forward.h)

// an observation checked and turned into the model's units by Policy::prepare (images decoded, resized and cut
// into patches, instruction tokenised, state normalised, noise drawn): its bytes are no longer needed. Consumed
// by the infer() of the policy that prepared it.
struct PreparedObservation {
    ActionChunk result;  // refused: its status and error; else unknown_words and preprocess_ms so far
    std::shared_ptr<Prepared> input;  // null when refused
    const void* prepared_by = nullptr;  // the policy's identity, checked by infer()
    bool ok() const { return input != nullptr; }
};

// where the expert looks for one observation (paper Fig. 4; docs/model.md, "Attention read-out"). Weights are
// softmax weights averaged over heads; the expert's are also averaged over its N Euler steps.
struct AttentionReadout {
    enum class Row { language_state, goal, latent, visual };
    std::vector<Row> condition_rows;  // what each row of the expert's conditioning C_l is (the same every layer)
    int horizon = 0, latents = 0, visual_tokens = 0;  // visual tokens: camera-major, each a row-major patch grid
    std::vector<std::vector<float>> action_to_condition;  // per layer: (horizon, C_l rows), row-major
    std::vector<std::vector<float>> latent_to_visual;     // per layer: (latents, visual tokens); none without LIT's interface
    // per layer, the action rows' mean attention routed to the visual tokens: a visual row keeps its weight, a
    // latent spreads its weight by that layer's latent -> visual attention, language, state and goal rows reach
    // none. visual is the layers' mean normalised to sum to one; visual_mass the share that reached them.
    std::vector<float> visual;
    float visual_mass = 0;
    ActionChunk chunk;  // this pass's chunk, the same infer() returns for the observation
};

// the farthest a state (or goal) value may lie from the checkpoint's mean, in its standard deviations (the
// normalisation statistics of its training data); prepare() refuses one beyond, naming it. Far enough for any
// state a robot reaches (a dimension constant in training has std 1e-4: 1 unit), near enough that no value
// overflows inside the network: 3e38 came back as NaN actions, 1e30 to 1e37 as one saturated chunk.
constexpr float max_state_deviations = 1e4f;

class Policy {
public:
    // maps and validates the checkpoint; throws Error naming the problem.
    // precision bf16 runs every matrix product with bf16 operands (fp32 accumulation) and throws where this build
    // or CPU cannot (docs/performance.md, "The bf16 lever").
    static std::shared_ptr<const Policy> load(const std::string& path, const CheckpointLimits& limits = {},
                                              CheckpointStorage storage = CheckpointStorage::mapped,
                                              Precision precision = Precision::fp32);
    ~Policy();

    // runs B observations in one batched pass. A bad observation gets its own error result and does not
    // affect the others. Thread-safe: concurrent calls use separate scratch buffers.
    std::vector<ActionChunk> infer(std::span<const Observation> batch) const;
    ActionChunk infer(const Observation& obs) const;
    // the same in two steps: prepare() does the per-request work (decoding, resizing, tokenising; refusals), and
    // is thread-safe and independent of any batch; infer() consumes the prepared inputs (moved out, so each
    // runs once) in one batched pass. An observation prepared by another policy gets an internal error result.
    PreparedObservation prepare(const Observation& obs) const;
    std::vector<ActionChunk> infer(std::span<PreparedObservation> batch) const;

    // the attention read-out of one observation; throws Error for an observation infer() refuses or a model that
    // reads no image. Slower than infer() (it keeps every weight): for debugging, not serving.
    AttentionReadout attention(const Observation& obs) const;

    // checks one observation without running the model; returns the error message or empty.
    std::string check(const Observation& obs) const;

    const ModelConfig& config() const;
    const Normalization& normalization() const;
    const std::vector<std::string>& vocabulary() const;
    const Checkpoint& checkpoint() const;
    Precision precision() const;
    // multiply-add FLOPs (2 per MAC) of one request with an instruction of n_lang_tokens tokens.
    double flops_per_request(int n_lang_tokens) const;

    struct Impl;

private:
    explicit Policy(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
};

// empty when this build and CPU run the precision's products; else why not (bf16: no oneDNN, no bf16 kernel).
std::string precision_unavailable(Precision precision);

// writes a randomly initialised checkpoint for any config (tests and benchmarks before trained models exist).
void write_random_checkpoint(const std::string& path, ModelConfig config, const std::vector<std::string>& vocabulary,
                             uint64_t seed);

}  // namespace lit
