// lit/observation.h - what a robot sends (Observation: camera images, instruction, state, seed) and what it gets
// back (ActionChunk), shared by the engine, the client library and the server. Nothing here needs the engine.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lit {

enum class ImageEncoding { raw_rgb8, jpeg, png };

// one camera's image; bytes are borrowed from the caller for the duration of infer().
struct CameraImage {
    std::string camera;
    ImageEncoding encoding = ImageEncoding::raw_rgb8;
    int width = 0, height = 0;  // required for raw_rgb8; for jpeg/png 0 means "any", else must match
    std::span<const uint8_t> bytes;
};

struct Observation {
    std::vector<CameraImage> images;  // exactly the config's cameras, any order
    std::string instruction;
    std::vector<float> state;               // state_dim values, un-normalised
    std::optional<std::vector<float>> goal;  // terminal pose g, only for conditioning = stage1
    uint64_t seed = 0;                       // noise seed; the same seed gives the same chunk
};

enum class Status { ok, invalid_argument, internal };

struct ActionChunk {
    Status status = Status::ok;
    std::string error;          // names the problem when status != ok
    int horizon = 0, action_dim = 0;
    std::vector<float> actions;  // (horizon, action_dim) row-major, un-normalised
    std::vector<float> goal_pose;  // predicted terminal pose g_hat (state_dim), empty without a pose decoder
    std::vector<std::string> unknown_words;  // instruction words not in the vocabulary, read as <unk>
    double preprocess_ms = 0, inference_ms = 0;  // inference_ms is the whole batch's forward pass
    bool ok() const { return status == Status::ok; }
};

}  // namespace lit
