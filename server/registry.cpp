// registry.cpp - model loading, versioning by content hash, atomic swap, repository scan.
#include "registry.h"

#include "request.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>

namespace lit::server {

namespace fs = std::filesystem;

namespace {

msg::ModelInfo info_of(const Model& model) { return model_info(model.name, model.version, model.policy->config()); }

}  // namespace

bool path_inside(const fs::path& root, const fs::path& p) {
    // component-wise, so /repo-old is not inside /repo
    const auto [r, q] = std::mismatch(root.begin(), root.end(), p.begin(), p.end());
    return r == root.end() && q != p.end();
}

std::string model_name_problem(const std::string& name) {
    if (name.empty()) return "a model needs a name";
    if (name.size() > 64) return "model name is longer than 64 characters";
    // the name is not echoed: it may hold anything
    for (char c : name)
        if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-' && c != '.')
            return "model name has a character outside [A-Za-z0-9_.-]";
    if (name[0] == '.' || name.find("..") != std::string::npos) return "model name '" + name + "' starts with '.' or holds '..'";
    return "";
}

std::string path_in_repository(const std::string& repository, const std::string& path) {
    if (repository.empty()) throw Error("no model repository is configured: only the configured checkpoints can be reloaded");
    std::error_code ec;
    const fs::path root = fs::canonical(repository, ec);
    if (ec) throw Error("cannot resolve the repository " + repository + ": " + ec.message());
    const fs::path real = fs::canonical(fs::path(path).is_absolute() ? fs::path(path) : root / path, ec);
    if (ec) throw Error("cannot resolve " + path + ": " + ec.message());
    if (!path_inside(root, real))
        throw Error(path + " resolves to " + real.string() + ", outside the repository " + root.string());
    if (!fs::is_regular_file(real, ec)) throw Error(path + " is not a regular file");
    return real.string();
}

std::shared_ptr<const Model> Registry::get(const std::string& name) const {
    std::lock_guard lock(mutex_);
    const std::string& n = name.empty() ? (default_.empty() && !models_.empty() ? models_.begin()->first : default_)
                                        : name;
    auto it = models_.find(n);
    return it == models_.end() ? nullptr : it->second;
}

std::shared_ptr<const Model> Registry::load(const std::string& name, const std::string& path) {
    if (auto problem = model_name_problem(name); !problem.empty()) throw Error(problem);
    auto m = std::make_shared<Model>();
    m->name = name;
    m->path = path;
    // the engine checks the size and tensor-count limits before reading; hashing only after, so an oversized
    // file is not read through. Throws Error naming the problem; the old version stays.
    try {
        m->policy = Policy::load(path, limits_, storage_);
        m->version = content_hash(path);
    } catch (...) {
        tell(name, Event::refused, "");
        throw;
    }
    m->info = info_of(*m);
    m->loaded_at = std::chrono::system_clock::now();
    bool swapped;
    {
        std::lock_guard lock(mutex_);
        auto& slot = models_[name];
        swapped = slot != nullptr;
        slot = m;
    }
    tell(name, swapped ? Event::swapped : Event::loaded, m->version);
    return m;
}

bool Registry::unload(const std::string& name) {
    bool gone;
    {
        std::lock_guard lock(mutex_);
        gone = models_.erase(name) > 0;
    }
    if (gone) tell(name, Event::unloaded, "");
    return gone;
}

std::vector<std::shared_ptr<const Model>> Registry::list() const {
    std::lock_guard lock(mutex_);
    std::vector<std::shared_ptr<const Model>> v;
    for (const auto& [_, m] : models_) v.push_back(m);
    return v;
}

std::vector<msg::ModelInfo> Registry::infos() const {
    std::vector<msg::ModelInfo> v;
    for (const auto& m : list()) v.push_back(m->info);
    return v;
}

std::vector<std::string> Registry::names() const {
    std::vector<std::string> v;
    for (const auto& m : list()) v.push_back(m->name);
    return v;
}

void Registry::set_default(const std::string& name) {
    std::lock_guard lock(mutex_);
    default_ = name;
}

std::string Registry::default_name() const {
    std::lock_guard lock(mutex_);
    return default_.empty() && !models_.empty() ? models_.begin()->first : default_;
}

Registry::ScanResult Registry::scan(const std::string& dir) {
    ScanResult r;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
        if (entry.path().extension() != ".safetensors" || !entry.is_regular_file()) continue;
        // absolute: path_in_repository takes a relative path from the repository, and entry paths of a relative
        // repository (models/repo) already start with it
        const std::string name = entry.path().stem().string(), path = fs::absolute(entry.path()).string();
        // each file state is tried once: a broken file is reported once, not every scan
        const Stamp stamp{entry.last_write_time(ec), entry.file_size(ec)};
        if (ec || seen_[path] == stamp) continue;
        seen_[path] = stamp;
        try {
            const std::string real = path_in_repository(dir, path);  // a symlink out of the repository is not served
            const auto old = get(name);
            if (old && old->path == real && old->version == content_hash(real)) continue;
            load(name, real);
            r.loaded.push_back(name);
        } catch (const std::exception& e) {
            r.errors.push_back(e.what());
        }
    }
    // a repository that cannot be listed (missing, unreadable) is reported once, and again only when that changes
    const std::string problem = ec ? "cannot list " + dir + ": " + ec.message() : "";
    if (problem != list_problem_ && !problem.empty()) r.errors.push_back(problem + " (reported again only if this changes)");
    list_problem_ = problem;
    return r;
}

}  // namespace lit::server
