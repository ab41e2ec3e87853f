// backend.h - what runs a model's batches, chosen per model from the file it is loaded from (Triton's backends):
//
//   lit          a LIT checkpoint (safetensors) run by the engine (lit/policy.h); the default
//   torchscript  a TorchScript archive (a zip, torch.jit.save) run by LibTorch (backends/torchscript.cpp);
//                its contract: docs/serving.md, "TorchScript policies"
//
// The batcher, registry (versions, hot swap, refusal), metrics, deadlines and both front ends are one path for
// every backend; nothing in service.cpp branches on the kind. A backend is immutable once loaded and thread-safe:
// prepare() runs on the prepare pool's threads, infer() on the batch workers, several at once.
#pragma once

#include "lit/checkpoint.h"
#include "lit/config.h"
#include "lit/observation.h"

#include <memory>
#include <span>
#include <string>
#include <vector>

namespace lit::server {

// what clients must send and get back: the metadata the server publishes and checks requests against.
struct ModelShape {
    std::vector<std::string> cameras;
    int image_size = 0, state_dim = 0, action_dim = 0, horizon = 0;
};
ModelShape shape_of(const ModelConfig& config);

class Backend;

// one observation in a backend's own units (images decoded and resized, instruction tokenised, noise drawn).
struct PreparedInput {
    ActionChunk result;              // refused: its status and error; else unknown_words and preprocess_ms
    std::shared_ptr<void> input;     // the backend's own type; null when refused
    const Backend* by = nullptr;     // the backend that prepared it: infer() refuses another's
    bool ok() const { return input != nullptr; }
};

class Backend {
public:
    virtual ~Backend() = default;
    virtual const char* kind() const = 0;  // "lit" | "torchscript"
    virtual const ModelShape& shape() const = 0;
    // the model's version: the content hash (lit/checkpoint.h) of the file's bytes as loaded, so a file replaced
    // after it was read is never served under the new file's version
    virtual const std::string& version() const = 0;
    // the request's own work and its refusals (INVALID_ARGUMENT naming the problem); never throws
    virtual PreparedInput prepare(const Observation& obs) const = 0;
    // one pass over inputs this backend prepared (moved out, so each runs once); one chunk per input, in order.
    // threads: the batch's thread count (lit/threads.h), already set for OpenMP on the calling thread.
    // Throws only when the whole pass failed (every request of it is answered INTERNAL).
    virtual std::vector<ActionChunk> infer(std::span<PreparedInput> batch, int threads) const = 0;
};

struct BackendOptions {
    CheckpointLimits limits;  // the file's size (and a LIT checkpoint's tensors), checked before it is read
    CheckpointStorage storage = CheckpointStorage::copied;  // LIT only: a TorchScript archive is always read whole
    Precision precision = Precision::fp32;                  // LIT only
};

enum class FileKind { lit, torchscript };
// the kind of a model file from its first bytes: a zip archive ("PK\3\4") is TorchScript, anything else is read
// as a LIT checkpoint (whose loader names what is wrong with it). Throws Error when unreadable.
FileKind file_kind(const std::string& path);

// loads path with the backend its kind names; throws Error naming the file and the problem (a TorchScript file
// in a build without LibTorch included).
std::shared_ptr<const Backend> load_backend(const std::string& path, const BackendOptions& options = {});

// the backends (backends/*.cpp)
std::shared_ptr<const Backend> load_lit(const std::string& path, const BackendOptions& options);
std::shared_ptr<const Backend> load_torchscript(const std::string& path, const BackendOptions& options);

}  // namespace lit::server
