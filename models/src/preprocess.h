// preprocess.h - camera images to patch rows (docs/model.md, "Inputs and preprocessing").
#pragma once

#include "layers.h"
#include "lit/policy.h"

namespace lit {

// decodes and resizes one image to image_size^2 RGB, maps pixels to [-1, 1] and writes its
// (P, 3 patch_size^2) patch rows into out. Throws Error naming the problem.
void image_to_patches(const CameraImage& image, int image_size, int patch_size, MatRef out);

}  // namespace lit
