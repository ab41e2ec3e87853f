#include "lit/image.h"

#include <algorithm>

namespace lit {

namespace {

uint32_t be32(const uint8_t* p) { return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3]; }
int be16(const uint8_t* p) { return int(p[0]) << 8 | p[1]; }

}  // namespace

std::optional<ImageSize> encoded_image_size(std::span<const uint8_t> b) {
    // PNG: 8-byte signature, then the IHDR chunk (length, "IHDR", width, height), always first
    static constexpr uint8_t png[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (b.size() >= 24 && std::equal(png, png + 8, b.begin())) {
        if (b[12] != 'I' || b[13] != 'H' || b[14] != 'D' || b[15] != 'R') return std::nullopt;
        const uint32_t w = be32(&b[16]), h = be32(&b[20]);
        if (w > 0x7fffffff || h > 0x7fffffff) return std::nullopt;  // PNG's own bound: 2^31 - 1
        return ImageSize{int(w), int(h)};
    }
    // JPEG: SOI, then segments FF xx [length, payload]; SOF0-SOF15 (but DHT C4, JPG C8, DAC CC) carry
    // precision, height, width. The scan (SOS) or the end before any SOF: no size.
    if (b.size() < 4 || b[0] != 0xFF || b[1] != 0xD8) return std::nullopt;
    size_t i = 2;
    while (i + 1 < b.size()) {
        if (b[i] != 0xFF) return std::nullopt;
        const uint8_t m = b[i + 1];
        if (m == 0xFF) {  // fill byte
            ++i;
            continue;
        }
        if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {  // markers without a length
            i += 2;
            continue;
        }
        if (i + 4 > b.size()) return std::nullopt;
        const int len = be16(&b[i + 2]);
        if (len < 2) return std::nullopt;
        if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
            if (len < 7 || i + 9 > b.size()) return std::nullopt;
            return ImageSize{be16(&b[i + 7]), be16(&b[i + 5])};
        }
        if (m == 0xDA || m == 0xD9) return std::nullopt;
        i += 2 + size_t(len);
    }
    return std::nullopt;
}

}  // namespace lit
