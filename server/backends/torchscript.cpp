// backends/torchscript.cpp - the `torchscript` backend: a module saved by torch.jit.save with lit_meta.json inside,
// run by LibTorch. The contract (inputs, metadata, threads, errors): docs/serving.md, "TorchScript policies".
#include "backend.h"

#include "lit/noise.h"
#include "lit/pixels.h"
#include "lit/quote.h"
#include "lit/tokenizer.h"

#include <nlohmann/json.hpp>
#include <ATen/Parallel.h>
#include <torch/script.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>

namespace lit::server {

namespace {

constexpr const char* meta_file = "lit_meta.json";
constexpr const char* meta_format = "lit-torchscript/1";

enum class InstructionAs { tokens, text };

// lit_meta.json: what the module reads and returns (docs/serving.md lists the keys)
struct Meta {
    ModelShape shape;
    InstructionAs instruction = InstructionAs::tokens;
    std::vector<std::string> vocabulary;  // tokens: vocabulary[0] is "<unk>", the padding id is its size
    int max_lang_tokens = 0;
};

Meta read_meta(const std::string& text) {
    if (text.empty())
        throw Error(std::string("the archive has no ") + meta_file +
                    " (torch.jit.save(module, path, _extra_files={'lit_meta.json': json.dumps(meta)}); docs/serving.md)");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
        throw Error(std::string(meta_file) + " is not valid JSON: " + e.what());
    }
    const auto problem = [](const std::string& what) { return Error(std::string(meta_file) + ": " + what); };
    if (!j.is_object()) throw problem("not a JSON object");
    static const std::set<std::string> known = {"format", "cameras", "image_size", "state_dim", "action_dim", "horizon",
                                                "instruction", "vocabulary", "max_lang_tokens"};
    for (const auto& [key, _] : j.items())
        if (!known.count(key)) throw problem("unknown key " + quote(key));
    if (j.value("format", "") != meta_format) throw problem(std::string("'format' must be '") + meta_format + "'");
    Meta m;
    const auto positive = [&](const char* key, int at_most) {
        if (!j.contains(key) || !j[key].is_number_integer()) throw problem(std::string("'") + key + "' must be an integer");
        const int64_t v = j[key].get<int64_t>();
        if (v < 1 || v > at_most) throw problem(std::string("'") + key + "' = " + std::to_string(v) + " is outside 1-" + std::to_string(at_most));
        return int(v);
    };
    m.shape.image_size = positive("image_size", 1024);
    m.shape.state_dim = positive("state_dim", 4096);
    m.shape.action_dim = positive("action_dim", 4096);
    m.shape.horizon = positive("horizon", 4096);
    if (!j.contains("cameras") || !j["cameras"].is_array()) throw problem("'cameras' must be a list of names");
    for (const auto& c : j["cameras"]) {
        if (!c.is_string() || c.get<std::string>().empty()) throw problem("'cameras' holds something other than a name");
        const std::string name = c.get<std::string>();
        if (std::count(m.shape.cameras.begin(), m.shape.cameras.end(), name)) throw problem("camera " + quote(name) + " is named twice");
        m.shape.cameras.push_back(name);
    }
    if (m.shape.cameras.size() > 8) throw problem("more than 8 cameras");
    const std::string as = j.value("instruction", "tokens");
    if (as == "text") {
        m.instruction = InstructionAs::text;
        if (j.contains("vocabulary") || j.contains("max_lang_tokens"))
            throw problem("'vocabulary' and 'max_lang_tokens' belong to instruction 'tokens'");
    } else if (as == "tokens") {
        m.max_lang_tokens = positive("max_lang_tokens", 1024);
        if (!j.contains("vocabulary") || !j["vocabulary"].is_array()) throw problem("'vocabulary' must be a list of words");
        for (const auto& w : j["vocabulary"]) {
            if (!w.is_string()) throw problem("'vocabulary' holds a non-string");
            m.vocabulary.push_back(w.get<std::string>());
        }
        Tokenizer check(m.vocabulary);  // throws naming a bad word
    } else {
        throw problem("'instruction' must be 'tokens' or 'text', not " + quote(as));
    }
    return m;
}

// "forward(self, images: Dict[str, Tensor], ...) -> Tensor" of a schema, as a user wrote it
std::string signature(const c10::FunctionSchema& s) {
    std::string out = "forward(";
    for (size_t i = 0; i < s.arguments().size(); ++i)
        out += (i ? ", " : "") + s.arguments()[i].name() + (i ? ": " + s.arguments()[i].type()->annotation_str() : "");
    out += ") -> ";
    for (size_t i = 0; i < s.returns().size(); ++i) out += (i ? ", " : "") + s.returns()[i].type()->annotation_str();
    return out;
}

void check_signature(torch::jit::Module& module, InstructionAs as) {
    const std::string want = std::string("forward(self, images: Dict[str, Tensor], state: Tensor, ") +
                             (as == InstructionAs::tokens ? "tokens: Tensor" : "instruction: List[str]") +
                             ", noise: Tensor) -> Tensor";
    if (!module.find_method("forward")) throw Error("the module has no forward method; the contract is " + want);
    const auto& s = module.get_method("forward").function().getSchema();
    const std::vector<std::string> types = {"Dict[str, Tensor]", "Tensor", as == InstructionAs::tokens ? "Tensor" : "List[str]",
                                            "Tensor"};
    bool fits = s.arguments().size() == types.size() + 1 && s.returns().size() == 1 &&
                s.returns()[0].type()->annotation_str() == "Tensor";
    for (size_t i = 0; fits && i < types.size(); ++i) fits = s.arguments()[i + 1].type()->annotation_str() == types[i];
    if (!fits)
        throw Error("the module's " + signature(s) + " does not take what lit_meta.json's instruction '" +
                    (as == InstructionAs::tokens ? "tokens" : "text") + "' passes: " + want + " (docs/serving.md)");
}

// what went wrong inside the module: TorchScript's message (c10::Error's without its C++ backtrace, or a raise in
// the module's code) ends with the Python-style error
std::string last_line(std::string m) {
    while (!m.empty() && (m.back() == '\n' || m.back() == ' ')) m.pop_back();
    const auto last = m.rfind('\n');
    std::string line = last == std::string::npos ? m : m.substr(last + 1);
    if (line.size() > 400) line = line.substr(0, 400) + "...";
    return line;
}

std::string shape_text(c10::IntArrayRef sizes) {
    std::string s = "[";
    for (size_t i = 0; i < sizes.size(); ++i) s += (i ? ", " : "") + std::to_string(sizes[i]);
    return s + "]";
}

// one request in the module's units
struct Input {
    std::vector<std::vector<uint8_t>> pixels;  // per camera of the metadata, in its order
    std::vector<float> state;
    std::vector<int64_t> tokens;  // instruction tokens
    std::string instruction;      // instruction text
    std::vector<float> noise;     // (horizon, action_dim), lit::gaussian_noise(seed)
};

double ms_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

class TorchScriptBackend final : public Backend {
public:
    TorchScriptBackend(torch::jit::Module module, Meta meta, std::string version)
        : module_(std::move(module)), meta_(std::move(meta)), version_(std::move(version)) {
        if (meta_.instruction == InstructionAs::tokens) tokenizer_.emplace(meta_.vocabulary);
    }
    const char* kind() const override { return "torchscript"; }
    const ModelShape& shape() const override { return meta_.shape; }
    const std::string& version() const override { return version_; }

    PreparedInput prepare(const Observation& obs) const override {
        PreparedInput p;
        p.by = this;
        const auto t0 = std::chrono::steady_clock::now();
        try {
            p.input = std::make_shared<Input>(to_input(obs, &p.result.unknown_words));
        } catch (const Error& e) {
            p.result.status = Status::invalid_argument;
            p.result.error = e.what();
        } catch (const std::exception& e) {
            p.result.status = Status::internal;
            p.result.error = std::string("preprocessing failed: ") + e.what();
        }
        p.result.preprocess_ms = ms_since(t0);
        return p;
    }

    std::vector<ActionChunk> infer(std::span<PreparedInput> batch, int threads) const override {
        std::vector<ActionChunk> results(batch.size());
        std::vector<std::shared_ptr<Input>> inputs;
        std::vector<size_t> index;  // inputs[k] answers batch[index[k]]
        for (size_t i = 0; i < batch.size(); ++i) {
            results[i] = std::move(batch[i].result);
            if (!batch[i].input) continue;  // refused when prepared
            if (batch[i].by != this) {
                results[i].status = Status::internal;
                results[i].error = "input prepared by another model version";
            } else {
                inputs.push_back(std::static_pointer_cast<Input>(std::move(batch[i].input)));
                index.push_back(i);
            }
            batch[i].input.reset();
        }
        if (inputs.empty()) return results;
        if (threads > 0 && at::get_num_threads() != threads) at::set_num_threads(threads);
        const auto t0 = std::chrono::steady_clock::now();
        const at::Tensor out = run(inputs);
        const double inference_ms = ms_since(t0);
        const int H = meta_.shape.horizon, A = meta_.shape.action_dim;
        const float* a = out.data_ptr<float>();
        for (size_t k = 0; k < inputs.size(); ++k) {
            ActionChunk& r = results[index[k]];
            r.horizon = H, r.action_dim = A;
            r.actions.assign(a + k * H * A, a + (k + 1) * H * A);
            r.inference_ms = inference_ms;
        }
        return results;
    }

    // a batch of two made-up inputs, run once at load: a module whose shapes disagree with its metadata is refused
    // then, not on the first request (and the executor's first, profiling runs are spent before serving)
    void trial() const {
        for (int round = 0; round < 2; ++round) {
            std::vector<std::shared_ptr<Input>> inputs;
            for (int b = 0; b < 2; ++b) {
                auto in = std::make_shared<Input>();
                for (size_t c = 0; c < meta_.shape.cameras.size(); ++c)
                    in->pixels.emplace_back(size_t(meta_.shape.image_size) * meta_.shape.image_size * 3, uint8_t(128));
                in->state.assign(size_t(meta_.shape.state_dim), 0.0f);
                in->tokens = {0};
                in->instruction = "trial";
                in->noise.assign(size_t(meta_.shape.horizon) * meta_.shape.action_dim, 0.0f);
                inputs.push_back(std::move(in));
            }
            run(inputs);
        }
    }

private:
    Input to_input(const Observation& obs, std::vector<std::string>* unknown_words) const {
        const ModelShape& s = meta_.shape;
        Input in;
        for (const auto& img : obs.images)
            if (std::find(s.cameras.begin(), s.cameras.end(), img.camera) == s.cameras.end())
                throw Error("unknown camera " + quote(img.camera));
        for (const auto& cam : s.cameras) {
            const CameraImage* found = nullptr;
            for (const auto& img : obs.images)
                if (img.camera == cam) {
                    if (found) throw Error("camera " + quote(cam) + " is given twice");
                    found = &img;
                }
            if (!found) throw Error("camera '" + cam + "' is missing");
            in.pixels.push_back(square_rgb(*found, s.image_size));
        }
        if (int(obs.state.size()) != s.state_dim)
            throw Error("state has " + std::to_string(obs.state.size()) + " values, expected " + std::to_string(s.state_dim));
        for (size_t i = 0; i < obs.state.size(); ++i)
            if (!std::isfinite(obs.state[i])) throw Error("state[" + std::to_string(i) + "] is not finite");
        in.state = obs.state;
        if (tokenizer_) {
            const auto ids = tokenizer_->encode(obs.instruction, meta_.max_lang_tokens, unknown_words);
            if (ids.empty()) throw Error("instruction is empty (no word in " + quote(obs.instruction) + ")");
            in.tokens.assign(ids.begin(), ids.end());
        } else {
            if (obs.instruction.empty()) throw Error("instruction is empty");
            in.instruction = obs.instruction;
        }
        in.noise.resize(size_t(s.horizon) * s.action_dim);
        gaussian_noise(obs.seed, in.noise.data(), in.noise.size());
        return in;
    }

    // the batch as the module's arguments, the module, and its output checked: (B, horizon, action_dim) float32.
    // Throws Error naming the key that does not fit, or what the module raised.
    at::Tensor run(const std::vector<std::shared_ptr<Input>>& inputs) const {
        const ModelShape& s = meta_.shape;
        const int64_t B = int64_t(inputs.size()), side = s.image_size;
        c10::Dict<std::string, at::Tensor> images;
        for (size_t c = 0; c < s.cameras.size(); ++c) {
            at::Tensor t = torch::empty({B, side, side, 3}, torch::kUInt8);
            for (int64_t b = 0; b < B; ++b)
                std::memcpy(t.data_ptr<uint8_t>() + b * side * side * 3, inputs[size_t(b)]->pixels[c].data(), size_t(side * side * 3));
            images.insert(s.cameras[c], t);
        }
        at::Tensor state = torch::empty({B, s.state_dim}, torch::kFloat32), noise = torch::empty({B, s.horizon, s.action_dim}, torch::kFloat32);
        for (int64_t b = 0; b < B; ++b) {
            std::copy(inputs[size_t(b)]->state.begin(), inputs[size_t(b)]->state.end(), state.data_ptr<float>() + b * s.state_dim);
            std::copy(inputs[size_t(b)]->noise.begin(), inputs[size_t(b)]->noise.end(),
                      noise.data_ptr<float>() + b * s.horizon * s.action_dim);
        }
        c10::IValue instruction;
        if (tokenizer_) {
            // padded with the vocabulary's size: an embedding of size + 1 rows with padding_idx = size reads it
            at::Tensor tokens = torch::full({B, meta_.max_lang_tokens}, int64_t(meta_.vocabulary.size()), torch::kInt64);
            for (int64_t b = 0; b < B; ++b)
                std::copy(inputs[size_t(b)]->tokens.begin(), inputs[size_t(b)]->tokens.end(), tokens.data_ptr<int64_t>() + b * meta_.max_lang_tokens);
            instruction = tokens;
        } else {
            c10::List<std::string> text;
            for (const auto& in : inputs) text.push_back(in->instruction);
            instruction = text;
        }
        c10::IValue out;
        try {
            c10::InferenceMode guard;
            out = module_.forward({images, state, instruction, noise});
        } catch (const c10::Error& e) {
            throw Error("the module raised " + last_line(e.what_without_backtrace()));
        } catch (const std::exception& e) {  // torch::jit::JITException: a `raise` in the module's code
            throw Error("the module raised " + last_line(e.what()));
        }
        const std::string want = "a float32 tensor of shape " + shape_text({B, s.horizon, s.action_dim}) + " (batch, horizon, action_dim)";
        if (!out.isTensor()) throw Error("output: the module returned a " + out.tagKind() + ", expected " + want);
        at::Tensor t = out.toTensor();
        if (t.scalar_type() != torch::kFloat32 || t.sizes().vec() != std::vector<int64_t>{B, s.horizon, s.action_dim})
            throw Error("output: the module returned a " + std::string(c10::toString(t.scalar_type())) + " tensor of shape " +
                        shape_text(t.sizes()) + ", expected " + want);
        return t.contiguous();
    }

    mutable torch::jit::Module module_;  // a handle; forward() may run on several batch workers at once
    const Meta meta_;
    const std::string version_;
    std::optional<Tokenizer> tokenizer_;
};

}  // namespace

std::shared_ptr<const Backend> load_torchscript(const std::string& path, const BackendOptions& options) {
    try {
        // read whole, then loaded from memory: the version is the hash of exactly the bytes served
        std::error_code ec;
        const uintmax_t size = std::filesystem::file_size(path, ec);
        if (ec) throw Error("cannot read its size: " + ec.message());
        if (size > options.limits.max_file_bytes)
            throw Error(std::to_string(size) + " bytes, over the limit of " + std::to_string(options.limits.max_file_bytes));
        std::ifstream file(path, std::ios::binary);
        std::string bytes(size_t(size), '\0');
        if (!file.read(bytes.data(), std::streamsize(size))) throw Error("cannot read it");
        static std::once_flag interop;
        std::call_once(interop, [] {
            try {
                at::set_num_interop_threads(1);  // batches run on the server's own workers
            } catch (const c10::Error&) {
            }
        });
        torch::jit::ExtraFilesMap extra{{meta_file, ""}};
        torch::jit::Module module;
        try {
            std::istringstream in(bytes);
            module = torch::jit::load(in, torch::kCPU, extra);
        } catch (const c10::Error& e) {
            throw Error("not a loadable TorchScript archive: " + last_line(e.what_without_backtrace()));
        }
        module.eval();
        Meta meta = read_meta(extra[meta_file]);
        check_signature(module, meta.instruction);
        auto backend = std::make_shared<TorchScriptBackend>(std::move(module), std::move(meta), content_hash_of(bytes));
        try {
            backend->trial();
        } catch (const Error& e) {
            throw Error(std::string("a trial batch of 2 failed: ") + e.what());
        }
        return backend;
    } catch (const Error& e) {
        throw Error(path + ": " + e.what());
    }
}

}  // namespace lit::server
