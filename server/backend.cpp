// backend.cpp - a model file's kind from its first bytes, and the backend that loads it.
#include "backend.h"

#include <cerrno>
#include <cstring>
#include <fstream>

namespace lit::server {

FileKind file_kind(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot open: " + std::strerror(errno));
    char magic[4] = {};
    in.read(magic, sizeof magic);
    // torch.jit.save writes a zip archive; a safetensors file starts with its header's length (little-endian)
    return in.gcount() == 4 && std::memcmp(magic, "PK\x03\x04", 4) == 0 ? FileKind::torchscript : FileKind::lit;
}

std::shared_ptr<const Backend> load_backend(const std::string& path, const BackendOptions& options) {
    return file_kind(path) == FileKind::torchscript ? load_torchscript(path, options) : load_lit(path, options);
}

}  // namespace lit::server
