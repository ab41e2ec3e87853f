// fuzz_image: arbitrary image bytes with any declared encoding and size decode into patches or are refused
// with lit::Error. Input: [encoding byte][width byte][height byte][image bytes...].
#include "preprocess.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size < 3) return 0;
    lit::CameraImage img;
    img.camera = "agentview";
    img.encoding = static_cast<lit::ImageEncoding>(data[0] % 3);
    img.width = data[1], img.height = data[2];
    img.bytes = std::span<const uint8_t>(data + 3, size - 3);
    constexpr int side = 32, patch = 8;
    lit::RowMat patches((side / patch) * (side / patch), 3 * patch * patch);
    try {
        lit::image_to_patches(img, side, patch, patches);
    } catch (const lit::Error&) {
    }
    return 0;
}
