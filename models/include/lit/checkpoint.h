// lit/checkpoint.h - safetensors files, memory-mapped or read into a private copy (docs/model.md, "Checkpoint format").
#pragma once

#include "lit/config.h"

#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lit {

// one F32 tensor of a checkpoint; data points into the mapping or the private copy of the file.
struct TensorView {
    std::vector<int64_t> shape;
    const float* data = nullptr;
    size_t numel = 0;
};

// bounds checked before a file is read or its header parsed, so a hostile file cannot exhaust memory.
struct CheckpointLimits {
    uint64_t max_file_bytes = uint64_t(4) << 30;
    size_t max_tensors = 10000;
};

// how the bytes are held. mapped: pages shared with the page cache, nothing read up front; but a file rewritten or
// truncated in place changes the weights under the reader or kills it with SIGBUS. copied: read once into
// private memory, immune to what happens to the file afterwards (lit-server's default, docs/serving.md).
enum class CheckpointStorage { mapped, copied };

class Checkpoint {
public:
    // maps or reads the file and checks its structure: header, offsets, dtypes, finiteness. Throws Error.
    static Checkpoint open(const std::string& path, const CheckpointLimits& limits = {},
                           CheckpointStorage storage = CheckpointStorage::mapped);

    const TensorView& tensor(const std::string& name) const;  // throws Error if missing
    const std::map<std::string, TensorView>& tensors() const { return tensors_; }
    const std::map<std::string, std::string>& metadata() const { return metadata_; }
    const std::string& path() const { return path_; }
    size_t file_size() const;
    // the file's bytes as this checkpoint holds them (mapped or copied), so a version can be the hash of what is
    // served even if the file was replaced after it was read
    std::string_view bytes() const;

private:
    struct Mapping;
    std::shared_ptr<const Mapping> mapping_;  // shared so copies keep the pages alive
    std::string path_;
    std::map<std::string, TensorView> tensors_;
    std::map<std::string, std::string> metadata_;
};

// a tensor to write: name, shape and values (row-major).
struct TensorData {
    std::string name;
    std::vector<int64_t> shape;
    std::span<const float> values;
};

// writes a safetensors file atomically (a temporary file renamed into place, so a reader never sees half a file).
void write_checkpoint(const std::string& path, const std::vector<TensorData>& tensors,
                      const std::map<std::string, std::string>& metadata);

// 64-bit FNV-1a of a file's bytes as 16 hex digits: a checkpoint's version (served models, evaluation records).
// Throws Error when unreadable.
std::string content_hash(const std::string& path);
// the same hash of bytes in memory (a loaded checkpoint's bytes(), a description of an evaluation's episodes)
std::string content_hash_of(std::string_view bytes);

// the metadata a policy checkpoint carries (format, config, normalization, vocabulary, plus any extra keys).
std::map<std::string, std::string> policy_metadata(const ModelConfig& config, const Normalization& norm,
                                                   const std::vector<std::string>& vocabulary,
                                                   const std::map<std::string, std::string>& extra = {});

}  // namespace lit
