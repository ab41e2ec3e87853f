// preprocess.cpp - OpenCV decoding and resizing, then patchification.
#include "preprocess.h"

#include "lit/image.h"
#include "lit/pixels.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>

namespace lit {

namespace {

constexpr int max_side = 4096;  // larger images (declared, or in an encoded header) are refused before decoding

bool has_magic(std::span<const uint8_t> b, std::initializer_list<uint8_t> magic) {
    if (b.size() < magic.size()) return false;
    size_t i = 0;
    for (uint8_t m : magic)
        if (b[i++] != m) return false;
    return true;
}

cv::Mat decode_rgb(const CameraImage& img) {
    const std::string who = "camera '" + img.camera + "': ";
    if (img.width < 0 || img.height < 0 || img.width > max_side || img.height > max_side)
        throw Error(who + "image size " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                    " is out of range");
    if (img.encoding == ImageEncoding::raw_rgb8) {
        if (img.width == 0 || img.height == 0) throw Error(who + "raw RGB8 image needs its width and height");
        const size_t expected = size_t(img.width) * size_t(img.height) * 3;
        if (img.bytes.size() != expected)
            throw Error(who + "raw RGB8 image of " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                        " needs " + std::to_string(expected) + " bytes, got " + std::to_string(img.bytes.size()));
        return cv::Mat(img.height, img.width, CV_8UC3, const_cast<uint8_t*>(img.bytes.data()));
    }
    // cv::imdecode picks its decoder from the bytes, not from the declared encoding: the whole signature
    // (8 bytes for PNG) must be there, else data that starts like a PNG can reach another of OpenCV's
    // decoders (fuzz_image: "\x89PNG" then a DICOM header at byte 128 ran GDCM, which aborts on bad input).
    const bool jpeg = img.encoding == ImageEncoding::jpeg;
    if (jpeg ? !has_magic(img.bytes, {0xFF, 0xD8, 0xFF})
             : !has_magic(img.bytes, {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'}))
        throw Error(who + "data is not a " + (jpeg ? "JPEG" : "PNG") + " image");
    // the header's size first: a small file may decode to gigabytes (lit/image.h)
    const auto size = encoded_image_size(img.bytes);
    if (!size) throw Error(who + "cannot read the " + (jpeg ? "JPEG" : "PNG") + " header's image size");
    if (size->width > max_side || size->height > max_side)
        throw Error(who + "the " + (jpeg ? "JPEG" : "PNG") + " declares " + std::to_string(size->width) + "x" +
                    std::to_string(size->height) + " pixels, over the engine's limit of " + std::to_string(max_side) +
                    " a side");
    cv::Mat decoded;
    try {
        const cv::Mat buf(1, int(img.bytes.size()), CV_8U, const_cast<uint8_t*>(img.bytes.data()));
        decoded = cv::imdecode(buf, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
        throw Error(who + "cannot decode image: " + e.what());
    }
    if (decoded.empty()) throw Error(who + "cannot decode " + (jpeg ? "JPEG" : "PNG") + " data");
    if (decoded.depth() != CV_8U || decoded.channels() != 3)
        throw Error(who + "expected an 8-bit 3-channel colour image, got " + std::to_string(decoded.channels()) +
                    " channels");
    if ((img.width && decoded.cols != img.width) || (img.height && decoded.rows != img.height))
        throw Error(who + "declared " + std::to_string(img.width) + "x" + std::to_string(img.height) +
                    " but the image is " + std::to_string(decoded.cols) + "x" + std::to_string(decoded.rows));
    cv::Mat rgb;
    cv::cvtColor(decoded, rgb, cv::COLOR_BGR2RGB);
    return rgb;
}

cv::Mat square(const CameraImage& image, int side) {
    cv::Mat rgb = decode_rgb(image);
    if (rgb.cols == side && rgb.rows == side) return rgb;
    cv::Mat resized;
    cv::resize(rgb, resized, cv::Size(side, side), 0, 0, cv::INTER_AREA);
    return resized;
}

}  // namespace

std::vector<uint8_t> square_rgb(const CameraImage& image, int side) {
    const cv::Mat rgb = square(image, side);
    std::vector<uint8_t> out(size_t(side) * side * 3);
    for (int r = 0; r < side; ++r) std::copy_n(rgb.ptr<uint8_t>(r), size_t(side) * 3, out.data() + size_t(r) * side * 3);
    return out;
}

void image_to_patches(const CameraImage& image, int image_size, int patch_size, MatRef out) {
    const cv::Mat rgb = square(image, image_size);
    // patch (py, px) -> row py * (s / p) + px; inside a patch (row, column, channel) order, pixel / 127.5 - 1
    const int per_side = image_size / patch_size;
    for (int py = 0; py < per_side; ++py)
        for (int px = 0; px < per_side; ++px) {
            float* dst = out.row(py * per_side + px).data();
            for (int r = 0; r < patch_size; ++r) {
                const uint8_t* src = rgb.ptr<uint8_t>(py * patch_size + r) + px * patch_size * 3;
                for (int i = 0; i < patch_size * 3; ++i) *dst++ = float(src[i]) / 127.5f - 1.0f;
            }
        }
}

}  // namespace lit
