// image.h - the size an encoded image declares, read from its header without decoding it.
//
// Decoding a small file can take gigabytes: a 1.1 MB PNG of a 20000x20000 black image took 2.4 GB and 16 s in
// cv::imdecode. Sizes are therefore checked on the header before any decoder runs (the engine, and lit-server
// on arrival with limits.max_image_side).
#pragma once

#include <cstdint>
#include <optional>
#include <span>

namespace lit {

struct ImageSize {
    int width = 0, height = 0;
};

// a PNG's IHDR or a baseline/progressive JPEG's first SOF marker; nullopt for other bytes or a header cut short
std::optional<ImageSize> encoded_image_size(std::span<const uint8_t> bytes);

}  // namespace lit
