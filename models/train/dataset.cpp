// dataset.cpp - HDF5 reading with clear errors, statistics, vocabulary and batch assembly.
#include "dataset.h"

#include "lit/tokenizer.h"

#include <H5Cpp.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <set>

namespace lit::train {

namespace {

struct Where {
    std::string file, path;
    Error error(const std::string& what) const { return Error(file + ": " + path + ": " + what); }
};

std::string shape_string(const std::vector<hsize_t>& dims) {
    std::string s = "(";
    for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
    return s + ")";
}

std::vector<hsize_t> dims_of(const H5::DataSet& ds) {
    const H5::DataSpace space = ds.getSpace();
    std::vector<hsize_t> dims(size_t(space.getSimpleExtentNdims()));
    space.getSimpleExtentDims(dims.data());
    return dims;
}

H5::DataSet open_dataset(const H5::Group& g, const std::string& name, const Where& w) {
    if (!g.nameExists(name)) throw w.error("missing dataset '" + name + "'");
    return g.openDataSet(name);
}

// reads a (T, cols) numeric dataset as float; checks rank, width and the expected T (if >= 0).
std::vector<float> read_matrix(const H5::Group& g, const std::string& name, int cols, int64_t& T, const Where& w) {
    const H5::DataSet ds = open_dataset(g, name, w);
    const auto dims = dims_of(ds);
    const Where at{w.file, w.path + "/" + name};
    if (ds.getTypeClass() != H5T_FLOAT && ds.getTypeClass() != H5T_INTEGER)
        throw at.error("expected a numeric dataset");
    if (dims.size() != 2 || (cols >= 0 && int(dims[1]) != cols))
        throw at.error("expected shape (T, " + (cols >= 0 ? std::to_string(cols) : std::string("n")) + "), got " +
                       shape_string(dims));
    if (T >= 0 && int64_t(dims[0]) != T)
        throw at.error("has " + std::to_string(dims[0]) + " steps, other keys of the demo have " + std::to_string(T));
    T = int64_t(dims[0]);
    std::vector<float> out(dims[0] * dims[1]);
    if (!out.empty()) ds.read(out.data(), H5::PredType::NATIVE_FLOAT);
    return out;
}

// the data group's problem_info JSON attribute holds the task's instruction (LIBERO's create_dataset.py).
std::string read_instruction(const H5::Group& data, const Where& w) {
    if (!data.attrExists("problem_info")) throw w.error("attribute 'problem_info' is missing");
    const H5::Attribute attr = data.openAttribute("problem_info");
    if (attr.getTypeClass() != H5T_STRING) throw w.error("attribute 'problem_info' is not a string");
    std::string text;
    attr.read(attr.getStrType(), text);
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
        throw w.error(std::string("attribute 'problem_info' is not JSON: ") + e.what());
    }
    if (!j.is_object() || !j.contains("language_instruction") || !j["language_instruction"].is_string())
        throw w.error("attribute 'problem_info' has no string 'language_instruction'");
    const std::string instruction = j["language_instruction"].get<std::string>();
    if (Tokenizer::words(instruction).empty()) throw w.error("language_instruction '" + instruction + "' has no word");
    return instruction;
}

// demo names sorted by their number: demo_2 before demo_10.
std::vector<std::string> demo_names(const H5::Group& data) {
    std::vector<std::pair<long, std::string>> found;
    for (hsize_t i = 0; i < data.getNumObjs(); ++i) {
        const std::string name = data.getObjnameByIdx(i);
        if (name.rfind("demo_", 0) != 0) continue;
        char* end = nullptr;
        const long n = std::strtol(name.c_str() + 5, &end, 10);
        found.push_back({*end == 0 ? n : -1, name});
    }
    std::sort(found.begin(), found.end());
    std::vector<std::string> names;
    for (auto& f : found) names.push_back(f.second);
    return names;
}

void read_images(const H5::Group& obs, const std::string& key, int cam, const ModelConfig& m, bool flip, int64_t T,
                 const Where& w, Demo& demo) {
    const H5::DataSet ds = open_dataset(obs, key, w);
    const auto dims = dims_of(ds);
    const Where at{w.file, w.path + "/" + key};
    if (dims.size() != 4 || dims[3] != 3) throw at.error("expected images of shape (T, H, W, 3), got " + shape_string(dims));
    if (int64_t(dims[0]) != T)
        throw at.error("has " + std::to_string(dims[0]) + " frames, the demo has " + std::to_string(T) + " steps");
    if (ds.getTypeClass() != H5T_INTEGER || ds.getDataType().getSize() != 1) throw at.error("expected uint8 pixels");
    const int h = int(dims[1]), wd = int(dims[2]);
    std::vector<uint8_t> raw(size_t(T) * h * wd * 3);
    if (!raw.empty()) ds.read(raw.data(), H5::PredType::NATIVE_UINT8);
    const size_t frame = size_t(m.visual_tokens()) * m.patch_dim(), per_cam = size_t(m.patches_per_camera()) * m.patch_dim();
    for (int64_t t = 0; t < T; ++t)
        image_to_patch_pixels(raw.data() + size_t(t) * h * wd * 3, h, wd, m, flip,
                              demo.images.data() + size_t(t) * frame + cam * per_cam);
}

}  // namespace

void image_to_patch_pixels(const uint8_t* rgb, int height, int width, const ModelConfig& m, bool flip, uint8_t* out) {
    cv::Mat img(height, width, CV_8UC3, const_cast<uint8_t*>(rgb)), work;
    if (flip) {
        cv::rotate(img, work, cv::ROTATE_180);
        img = work;
    }
    if (img.cols != m.image_size || img.rows != m.image_size) {
        cv::Mat resized;
        cv::resize(img, resized, cv::Size(m.image_size, m.image_size), 0, 0, cv::INTER_AREA);
        img = resized;
    }
    // the engine's order (preprocess.cpp): patches row-major, each patch (row, column, channel)
    const int p = m.patch_size, per_side = m.image_size / p;
    for (int py = 0; py < per_side; ++py)
        for (int px = 0; px < per_side; ++px)
            for (int r = 0; r < p; ++r) {
                const uint8_t* src = img.ptr<uint8_t>(py * p + r) + px * p * 3;
                out = std::copy(src, src + p * 3, out);
            }
}

Dataset Dataset::load(const std::vector<std::string>& files, const DataOptions& options, const ModelConfig& model,
                      bool load_images) {
    if (files.empty()) throw Error("dataset: no HDF5 file given");
    H5::Exception::dontPrint();
    Dataset d;
    d.model_ = model;
    d.has_images_ = load_images;
    const int S = model.state_dim, A = model.action_dim;
    for (const auto& file : files) {
        try {
            H5::H5File f;
            try {
                f.openFile(file, H5F_ACC_RDONLY);
            } catch (const H5::Exception&) {
                throw Error(file + ": cannot open as an HDF5 file");
            }
            if (!f.nameExists("data")) throw Error(file + ": group 'data' is missing");
            const H5::Group data = f.openGroup("data");
            const int task = int(d.instructions_.size());
            d.instructions_.push_back(read_instruction(data, {file, "data"}));
            const auto names = demo_names(data);
            if (names.empty()) throw Error(file + ": data holds no demo_* group");
            for (const auto& name : names) {
                const Where w{file, "data/" + name};
                const H5::Group g = data.openGroup(name);
                if (!g.nameExists("obs")) throw w.error("group 'obs' is missing");
                const H5::Group obs = g.openGroup("obs");
                const Where wo{file, w.path + "/obs"};
                Demo demo;
                demo.task = task;
                int64_t T = -1;
                demo.actions = read_matrix(g, options.action_key, A, T, w);
                if (T == 0) throw w.error("demo is empty (0 steps)");
                // state = concatenation of the state keys, in order
                std::vector<std::vector<float>> parts;
                int width = 0;
                for (const auto& key : options.state_keys) {
                    parts.push_back(read_matrix(obs, key, -1, T, wo));
                    width += int(parts.back().size() / size_t(T));
                }
                if (width != S)
                    throw wo.error("state keys give " + std::to_string(width) + " values per step, the model expects " +
                                   std::to_string(S));
                demo.length = int(T);
                demo.states.resize(size_t(T) * S);
                for (int64_t t = 0, col = 0; t < T; ++t, col = 0)
                    for (const auto& p : parts) {
                        const size_t n = p.size() / size_t(T);
                        std::copy_n(p.data() + t * n, n, demo.states.data() + t * S + col);
                        col += int64_t(n);
                    }
                for (float v : demo.states) if (!std::isfinite(v)) throw wo.error("state holds a non-finite value");
                for (float v : demo.actions) if (!std::isfinite(v)) throw w.error("actions hold a non-finite value");
                if (load_images) {
                    demo.images.resize(size_t(T) * model.visual_tokens() * model.patch_dim());
                    for (size_t c = 0; c < model.cameras.size(); ++c) {
                        auto it = options.camera_keys.find(model.cameras[c]);
                        if (it == options.camera_keys.end())
                            throw Error("dataset: no camera_keys entry for camera '" + model.cameras[c] + "'");
                        read_images(obs, it->second, int(c), model, options.flip_images, T, wo, demo);
                    }
                }
                for (int t = 0; t < demo.length; ++t) d.index_.push_back({int(d.demos_.size()), t});
                d.demos_.push_back(std::move(demo));
            }
        } catch (const H5::Exception& e) {
            throw Error(file + ": HDF5 error: " + e.getDetailMsg());
        }
    }
    return d;
}

std::vector<std::string> Dataset::build_vocabulary() const {
    std::set<std::string> words;
    for (const auto& s : instructions_)
        for (auto& w : Tokenizer::words(s)) words.insert(w);
    words.erase("<unk>");
    std::vector<std::string> vocab = {"<unk>"};
    vocab.insert(vocab.end(), words.begin(), words.end());
    return vocab;
}

Normalization Dataset::compute_statistics() const {
    auto stats = [&](auto member, int dim, std::vector<float>& mean, std::vector<float>& std) {
        std::vector<double> sum(dim, 0.0), sq(dim, 0.0);
        double n = 0;
        for (const auto& demo : demos_) {
            const std::vector<float>& v = demo.*member;
            for (int t = 0; t < demo.length; ++t)
                for (int i = 0; i < dim; ++i) sum[i] += v[size_t(t) * dim + i], sq[i] += double(v[size_t(t) * dim + i]) * v[size_t(t) * dim + i];
            n += demo.length;
        }
        mean.resize(dim), std.resize(dim);
        for (int i = 0; i < dim; ++i) {
            const double m = sum[i] / n;
            mean[i] = float(m);
            std[i] = float(std::max(std::sqrt(std::max(sq[i] / n - m * m, 0.0)), 1e-4));
        }
    };
    Normalization norm;
    stats(&Demo::states, model_.state_dim, norm.state_mean, norm.state_std);
    stats(&Demo::actions, model_.action_dim, norm.action_mean, norm.action_std);
    return norm;
}

void Dataset::set_vocabulary(const std::vector<std::string>& vocabulary) {
    const Tokenizer tok(vocabulary);
    task_tokens_.clear();
    for (const auto& s : instructions_) {
        const auto ids = tok.encode(s, model_.max_lang_tokens);
        task_tokens_.emplace_back(ids.begin(), ids.end());
    }
}

Batch Dataset::batch(std::span<const int64_t> samples, const Normalization& norm, bool with_images) const {
    if (task_tokens_.empty()) throw Error("dataset: set_vocabulary() must come before batch()");
    if (with_images && !has_images_) throw Error("dataset: images were not loaded");
    const int64_t B = int64_t(samples.size());
    const int S = model_.state_dim, A = model_.action_dim, H = model_.horizon;
    size_t T = 1;
    for (auto s : samples) T = std::max(T, task_tokens_[demos_[index_[s].first].task].size());
    Batch b;
    b.tokens = torch::zeros({B, int64_t(T)}, torch::kInt64);
    b.lang_mask = torch::zeros({B, int64_t(T)}, torch::kBool);
    b.state = torch::empty({B, S});
    b.actions = torch::empty({B, H, A});
    b.goal = torch::empty({B, S});
    b.goal_valid = torch::empty({B});
    auto tok = b.tokens.accessor<int64_t, 2>();
    auto mask = b.lang_mask.accessor<bool, 2>();
    float *state = b.state.data_ptr<float>(), *act = b.actions.data_ptr<float>(), *goal = b.goal.data_ptr<float>();
    float* valid = b.goal_valid.data_ptr<float>();
    const size_t frame = size_t(model_.visual_tokens()) * model_.patch_dim();
    torch::Tensor pixels;
    if (with_images) pixels = torch::empty({B, model_.visual_tokens(), model_.patch_dim()}, torch::kUInt8);
    for (int64_t i = 0; i < B; ++i) {
        const auto [di, t] = index_[samples[i]];
        const Demo& d = demos_[di];
        const auto& ids = task_tokens_[d.task];
        for (size_t k = 0; k < ids.size(); ++k) tok[i][k] = ids[k], mask[i][k] = true;
        const int g = std::min(t + H, d.length - 1);
        for (int s = 0; s < S; ++s) {
            state[i * S + s] = (d.states[size_t(t) * S + s] - norm.state_mean[s]) / norm.state_std[s];
            goal[i * S + s] = (d.states[size_t(g) * S + s] - norm.state_mean[s]) / norm.state_std[s];
        }
        valid[i] = t + H <= d.length - 1 ? 1.0f : 0.0f;
        for (int h = 0; h < H; ++h) {
            const int at = std::min(t + h, d.length - 1);
            for (int a = 0; a < A; ++a)
                act[(i * H + h) * A + a] = (d.actions[size_t(at) * A + a] - norm.action_mean[a]) / norm.action_std[a];
        }
        if (with_images) std::copy_n(d.images.data() + size_t(t) * frame, frame, pixels.data_ptr<uint8_t>() + i * frame);
    }
    // pixel / 127.5 - 1 as the engine does
    if (with_images) b.patches = pixels.to(torch::kFloat32).div_(127.5f).sub_(1.0f);
    return b;
}

torch::Tensor patch_rows_to_images(const torch::Tensor& patches, const ModelConfig& m) {
    // (B, n_cam, k, k, p, p, 3) as (image, py, px, row, column, channel) -> (image, channel, py row, px column)
    const int64_t B = patches.size(0), n = B * int64_t(m.cameras.size()), p = m.patch_size, k = m.image_size / p;
    return patches.reshape({n, k, k, p, p, 3}).permute({0, 5, 1, 3, 2, 4}).reshape({n, 3, k * p, k * p});
}

torch::Tensor images_to_patch_rows(const torch::Tensor& images, const ModelConfig& m) {
    const int64_t n = images.size(0), p = m.patch_size, k = m.image_size / p, n_cam = int64_t(m.cameras.size());
    return images.reshape({n, 3, k, p, k, p}).permute({0, 2, 4, 3, 5, 1}).reshape({n / n_cam, n_cam * k * k, p * p * 3});
}

torch::Tensor augment_patches(const torch::Tensor& patches, const ModelConfig& m, const DataOptions& o,
                              std::mt19937_64& rng) {
    if (o.shift_pixels <= 0 && o.color_jitter <= 0) return patches;
    torch::Tensor img = patch_rows_to_images(patches, m);
    const int64_t n = img.size(0), s = m.image_size, pad = o.shift_pixels;
    std::uniform_int_distribution<int64_t> offset(0, 2 * std::max<int64_t>(pad, 0));
    std::uniform_real_distribution<double> jitter(-o.color_jitter, o.color_jitter);
    if (pad > 0) {
        const torch::Tensor padded = torch::nn::functional::pad(
            img, torch::nn::functional::PadFuncOptions({pad, pad, pad, pad}).mode(torch::kReplicate));
        std::vector<torch::Tensor> crops;
        for (int64_t i = 0; i < n; ++i) {
            const int64_t dy = offset(rng), dx = offset(rng);
            crops.push_back(padded[i].slice(1, dy, dy + s).slice(2, dx, dx + s));
        }
        img = torch::stack(crops);
    }
    if (o.color_jitter > 0) {
        // contrast about the image's mean, then brightness, in pixel units of [-1, 1]
        std::vector<float> contrast(static_cast<size_t>(n)), brightness(static_cast<size_t>(n));
        for (int64_t i = 0; i < n; ++i) contrast[size_t(i)] = float(1 + jitter(rng)), brightness[size_t(i)] = float(jitter(rng));
        const auto c = torch::tensor(contrast).view({n, 1, 1, 1}), b = torch::tensor(brightness).view({n, 1, 1, 1});
        const auto mean = img.mean({1, 2, 3}, true);
        img = ((img - mean) * c + mean + b).clamp(-1.0, 1.0);
    }
    return images_to_patch_rows(img.contiguous(), m);
}

}  // namespace lit::train
