// checkpoint.cpp - safetensors reader (mmap, or a private copy of the file) and writer.
#include "lit/checkpoint.h"

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

namespace lit {

using nlohmann::json;

namespace {
// safetensors' own limit on the header size; anything larger is not a header.
constexpr uint64_t max_header_bytes = 100u << 20;
}  // namespace

struct Checkpoint::Mapping {
    const uint8_t* bytes = nullptr;
    size_t size = 0;
    ~Mapping() {
        if (bytes) munmap(const_cast<uint8_t*>(bytes), size);
    }
};

size_t Checkpoint::file_size() const { return mapping_ ? mapping_->size : 0; }

std::string_view Checkpoint::bytes() const {
    return mapping_ ? std::string_view(reinterpret_cast<const char*>(mapping_->bytes), mapping_->size) : std::string_view();
}

const TensorView& Checkpoint::tensor(const std::string& name) const {
    auto it = tensors_.find(name);
    if (it == tensors_.end()) throw Error(path_ + ": tensor '" + name + "' is missing");
    return it->second;
}

Checkpoint Checkpoint::open(const std::string& path, const CheckpointLimits& limits, CheckpointStorage storage) {
    auto fail = [&](const std::string& what) { return Error(path + ": " + what); };

    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw fail(std::string("cannot open: ") + std::strerror(errno));
    struct stat st {};
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        ::close(fd);
        throw fail("not a regular file");
    }
    if (uint64_t(st.st_size) > limits.max_file_bytes) {
        ::close(fd);
        throw fail("file is " + std::to_string(st.st_size) + " bytes, over the limit of " +
                   std::to_string(limits.max_file_bytes));
    }
    auto mapping = std::make_shared<Mapping>();
    mapping->size = static_cast<size_t>(st.st_size);
    if (mapping->size < 8) {
        ::close(fd);
        throw fail("truncated: " + std::to_string(mapping->size) + " bytes, shorter than the 8-byte header length");
    }
    if (storage == CheckpointStorage::mapped) {
        void* p = mmap(nullptr, mapping->size, PROT_READ, MAP_PRIVATE, fd, 0);
        ::close(fd);
        if (p == MAP_FAILED) throw fail(std::string("mmap failed: ") + std::strerror(errno));
        mapping->bytes = static_cast<const uint8_t*>(p);
    } else {
        void* p = mmap(nullptr, mapping->size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (p == MAP_FAILED) {
            ::close(fd);
            throw fail(std::string("cannot allocate ") + std::to_string(mapping->size) + " bytes: " + std::strerror(errno));
        }
        mapping->bytes = static_cast<const uint8_t*>(p);  // unmapped by ~Mapping from here on, also when this throws
        for (size_t done = 0; done < mapping->size;) {
            const ssize_t n = pread(fd, static_cast<uint8_t*>(p) + done, mapping->size - done, off_t(done));
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0) {
                const std::string why = n < 0 ? std::string("read failed: ") + std::strerror(errno) : "file shrank while being read";
                ::close(fd);
                throw fail(why);
            }
            done += size_t(n);
        }
        ::close(fd);
        mprotect(p, mapping->size, PROT_READ);
    }

    uint64_t header_len = 0;
    for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | mapping->bytes[i];  // little-endian
    // a safetensors header starts with '{' right after its length: name what the file is instead
    if (mapping->size > 8 && mapping->bytes[8] != '{') {
        const auto starts = [&](std::initializer_list<uint8_t> magic) {
            return mapping->size >= magic.size() && std::equal(magic.begin(), magic.end(), mapping->bytes);
        };
        const char* kind = starts({0x89, 'P', 'N', 'G'})         ? " (looks like PNG)"
                           : starts({0xFF, 0xD8, 0xFF})          ? " (looks like JPEG)"
                           : starts({0x89, 'H', 'D', 'F'})       ? " (looks like HDF5)"
                           : starts({'P', 'K', 0x03, 0x04})      ? " (looks like a zip archive, e.g. a PyTorch .pt)"
                           : starts({0x80})                      ? " (looks like a Python pickle)"
                                                                 : "";
        throw fail(std::string("not a safetensors file") + kind);
    }
    if (header_len > max_header_bytes) throw fail("header length " + std::to_string(header_len) + " is implausible");
    if (8 + header_len > mapping->size)
        throw fail("truncated: header needs " + std::to_string(header_len) + " bytes, file has " +
                   std::to_string(mapping->size - 8));
    json header;
    try {
        header = json::parse(mapping->bytes + 8, mapping->bytes + 8 + header_len);
    } catch (const json::exception& e) {
        throw fail(std::string("header is not valid JSON: ") + e.what());
    }
    if (!header.is_object()) throw fail("header is not a JSON object");
    if (header.size() > limits.max_tensors + 1)  // + __metadata__
        throw fail("header lists " + std::to_string(header.size()) + " entries, over the limit of " +
                   std::to_string(limits.max_tensors) + " tensors");

    Checkpoint ck;
    ck.path_ = path;
    const uint8_t* data = mapping->bytes + 8 + header_len;
    const uint64_t data_size = mapping->size - 8 - header_len;
    std::vector<std::pair<uint64_t, uint64_t>> ranges;
    for (const auto& item : header.items()) {
        const std::string& name = item.key();
        const json& entry = item.value();
        if (name == "__metadata__") {
            if (!entry.is_object()) throw fail("__metadata__ is not an object");
            for (const auto& [k, v] : entry.items()) {
                if (!v.is_string()) throw fail("__metadata__ value '" + k + "' is not a string");
                ck.metadata_[k] = v.get<std::string>();
            }
            continue;
        }
        auto bad = [&](const std::string& what) { return fail("tensor '" + name + "': " + what); };
        if (!entry.is_object() || !entry.contains("dtype") || !entry.contains("shape") ||
            !entry.contains("data_offsets"))
            throw bad("entry needs dtype, shape and data_offsets");
        if (!entry["dtype"].is_string()) throw bad("dtype is not a string");
        const std::string dtype = entry["dtype"].get<std::string>();
        if (dtype != "F32") throw bad("unsupported dtype " + dtype + " (only F32)");
        TensorView view;
        uint64_t numel = 1;
        if (!entry["shape"].is_array()) throw bad("shape is not a list");
        for (const auto& dim : entry["shape"]) {
            if (!dim.is_number_unsigned()) throw bad("shape has a non-integer or negative dimension");
            const uint64_t n = dim.get<uint64_t>();
            if (n != 0 && numel > (uint64_t(1) << 40) / n) throw bad("shape is too large");
            numel *= n;
            view.shape.push_back(static_cast<int64_t>(n));
        }
        const auto& off = entry["data_offsets"];
        if (!off.is_array() || off.size() != 2 || !off[0].is_number_unsigned() || !off[1].is_number_unsigned())
            throw bad("data_offsets must be two non-negative integers");
        const uint64_t begin = off[0].get<uint64_t>(), end = off[1].get<uint64_t>();
        if (begin > end || end > data_size)
            throw bad("data_offsets [" + std::to_string(begin) + ", " + std::to_string(end) +
                      "] out of range (data is " + std::to_string(data_size) + " bytes)");
        if (end - begin != numel * sizeof(float))
            throw bad("data_offsets span " + std::to_string(end - begin) + " bytes, shape needs " +
                      std::to_string(numel * sizeof(float)));
        if ((reinterpret_cast<uintptr_t>(data + begin) % alignof(float)) != 0) throw bad("data is not 4-byte aligned");
        view.data = reinterpret_cast<const float*>(data + begin);
        view.numel = numel;
        for (size_t i = 0; i < numel; ++i)
            if (!std::isfinite(view.data[i])) throw bad("holds a NaN or infinite value at index " + std::to_string(i));
        ranges.emplace_back(begin, end);
        ck.tensors_.emplace(name, std::move(view));
    }
    std::sort(ranges.begin(), ranges.end());
    for (size_t i = 1; i < ranges.size(); ++i)
        if (ranges[i].first < ranges[i - 1].second) throw fail("tensor data ranges overlap");
    ck.mapping_ = std::move(mapping);
    return ck;
}

std::map<std::string, std::string> policy_metadata(const ModelConfig& config, const Normalization& norm,
                                                   const std::vector<std::string>& vocabulary,
                                                   const std::map<std::string, std::string>& extra) {
    std::map<std::string, std::string> m = extra;
    m["format"] = "lit-serve/1";
    m["config"] = to_json(config).dump();
    m["normalization"] = to_json(norm).dump();
    m["vocabulary"] = json(vocabulary).dump();
    return m;
}

void write_checkpoint(const std::string& path, const std::vector<TensorData>& tensors,
                      const std::map<std::string, std::string>& metadata) {
    json header = json::object();
    header["__metadata__"] = metadata;
    uint64_t offset = 0;
    for (const auto& t : tensors) {
        uint64_t numel = 1;
        for (auto d : t.shape) numel *= static_cast<uint64_t>(d);
        if (numel != t.values.size())
            throw Error("write_checkpoint: tensor '" + t.name + "' has " + std::to_string(t.values.size()) +
                        " values for a shape of " + std::to_string(numel));
        header[t.name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {offset, offset + numel * 4}}};
        offset += numel * 4;
    }
    std::string text = header.dump();
    text.append((8 - (8 + text.size()) % 8) % 8, ' ');  // data starts 8-byte aligned

    const std::string tmp = path + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw Error("write_checkpoint: cannot create " + tmp);
        uint8_t len[8];
        for (int i = 0; i < 8; ++i) len[i] = static_cast<uint8_t>(uint64_t(text.size()) >> (8 * i));
        out.write(reinterpret_cast<const char*>(len), 8);
        out.write(text.data(), static_cast<std::streamsize>(text.size()));
        for (const auto& t : tensors)
            out.write(reinterpret_cast<const char*>(t.values.data()), static_cast<std::streamsize>(t.values.size_bytes()));
        if (!out.flush()) throw Error("write_checkpoint: write to " + tmp + " failed");
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0)
        throw Error("write_checkpoint: cannot rename " + tmp + " to " + path + ": " + std::strerror(errno));
}

namespace {
constexpr uint64_t fnv_offset = 14695981039346656037ull, fnv_prime = 1099511628211ull;
uint64_t fnv1a(uint64_t h, const char* data, size_t n) {
    for (size_t i = 0; i < n; ++i) h = (h ^ uint8_t(data[i])) * fnv_prime;
    return h;
}
std::string hex16(uint64_t h) {
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
    return hex;
}
}  // namespace

std::string content_hash(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("cannot read " + path);
    uint64_t h = fnv_offset;
    std::vector<char> buf(1 << 20);
    while (in) {
        in.read(buf.data(), std::streamsize(buf.size()));
        h = fnv1a(h, buf.data(), size_t(in.gcount()));
    }
    return hex16(h);
}

std::string content_hash_of(std::string_view bytes) { return hex16(fnv1a(fnv_offset, bytes.data(), bytes.size())); }

}  // namespace lit
