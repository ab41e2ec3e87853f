// registry.cpp - model loading, versioning by content hash, atomic swap.
#include "registry.h"

#include "repository.h"
#include "request.h"


namespace lit::server {

namespace {

msg::ModelInfo info_of(const Model& model) { return model_info(model.name, model.version, model.backend->shape()); }

}  // namespace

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
    // the backend checks the size limits before reading; the version is the hash of the bytes it loaded, so a file
    // replaced after it was read is never served under the new file's version. Throws Error naming the problem;
    // the old version stays.
    try {
        m->backend = load_backend(path, {limits_, storage_, precisions_.of(name)});
        m->version = m->backend->version();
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
        files_[name] = path;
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

std::string Registry::file_of(const std::string& name) const {
    std::lock_guard lock(mutex_);
    auto it = files_.find(name);
    return it == files_.end() ? "" : it->second;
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

}  // namespace lit::server
