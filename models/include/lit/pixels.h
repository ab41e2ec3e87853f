// lit/pixels.h - a camera image as a model reads it: decoded (raw RGB8, or JPEG / PNG with the engine's checks
// and size bounds) and resized to side x side (OpenCV INTER_AREA), RGB, row 0 at the top. The LIT engine cuts
// these pixels into patches; lit-server's TorchScript backend hands them to the module as uint8.
#pragma once

#include "lit/observation.h"

#include <cstdint>
#include <vector>

namespace lit {

// side * side * 3 bytes, row-major (row, column, channel). Throws Error naming the camera and the problem.
std::vector<uint8_t> square_rgb(const CameraImage& image, int side);

}  // namespace lit
