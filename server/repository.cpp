// repository.cpp - names, path confinement, what a LOAD may open, and the scan of a repository folder.
#include "repository.h"

#include <algorithm>
#include <cctype>

namespace lit::server {

namespace fs = std::filesystem;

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

bool is_model_file(const fs::path& p) { return p.extension() == ".safetensors" || p.extension() == ".pt"; }

namespace {

// messages go to clients, whose working directory is not the server's: the repository by its absolute path
std::string absolute(const std::string& repository) {
    std::error_code ec;
    const fs::path a = fs::absolute(repository, ec);
    return ec ? repository : a.lexically_normal().string();
}

// the models a repository folder serves, by name: "a, b", or "no model"
std::string models_in(const fs::path& root) {
    std::vector<std::string> names;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(root, ec))
        if (is_model_file(entry.path())) names.push_back(entry.path().stem().string());
    std::sort(names.begin(), names.end());
    std::string s;
    for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
    return s.empty() ? "no model" : s;
}

}  // namespace

std::string path_in_repository(const std::string& repository, const std::string& path) {
    if (repository.empty())
        throw Error("no model repository is configured (--repository or models.repository): only the models the "
                    "server has served can be loaded again");
    std::error_code ec;
    const fs::path root = fs::canonical(repository, ec);
    if (ec) throw Error("cannot resolve the repository " + absolute(repository) + ": " + ec.message());
    const fs::path real = fs::canonical(fs::path(path).is_absolute() ? fs::path(path) : root / path, ec);
    if (ec) throw Error("cannot resolve " + (root / path).lexically_normal().string() + ": " + ec.message());
    if (!path_inside(root, real))
        throw Error(path + " resolves to " + real.string() + ", outside the repository " + root.string());
    if (!fs::is_regular_file(real, ec)) throw Error(path + " is not a regular file");
    return real.string();
}

std::string checkpoint_to_load(const std::string& repository, const std::string& name, const std::string& own_file,
                               const std::string& path) {
    std::error_code ec;
    if (!own_file.empty() && (path.empty() || fs::equivalent(path, own_file, ec))) {
        // a repository file is checked again: it may have been replaced by a symlink pointing out
        const fs::path root = repository.empty() ? fs::path() : fs::canonical(repository, ec);
        return !repository.empty() && !ec && path_inside(root, own_file) ? path_in_repository(repository, own_file)
                                                                         : own_file;
    }
    // the model's own file: <name>.safetensors, or <name>.pt where only that exists
    const std::string own = !fs::exists(fs::path(repository) / (name + ".safetensors"), ec) &&
                                    fs::exists(fs::path(repository) / (name + ".pt"), ec)
                                ? name + ".pt"
                                : name + ".safetensors";
    std::string real;
    try {
        real = path_in_repository(repository, path.empty() ? own : path);
    } catch (const Error& e) {
        if (repository.empty() || !fs::exists(repository, ec)) throw;
        const std::string root = fs::canonical(repository).string();
        if (path.empty()) throw Error(std::string(e.what()) + " (the repository " + root + " holds " + models_in(root) + ")");
        // say how to serve it: the repository only takes files under the model's own name
        throw Error(std::string(e.what()) + "; copy it in under the model's name first (cp " + path + " " + root + "/." +
                    own + ".part && mv " + root + "/." + own + ".part " + root + "/" + own + "), then load " + name +
                    " without --path");
    }
    // the repository serves each of its top-level .safetensors and .pt files as the model of that file's name:
    // loading one under another name would serve it twice (files in subfolders, or of other extensions, are not
    // scanned)
    const fs::path root = fs::canonical(repository);
    for (fs::path p : {fs::path(real), (fs::path(path).is_absolute() ? fs::path(path) : root / path).lexically_normal()})
        if (p.parent_path() == root && is_model_file(p) && p.stem() != name)
            throw Error(path + " is served by the repository as model '" + p.stem().string() + "'; to serve it as '" +
                        name + "', move it to " + (root / own).string() + " (mv is atomic), or load it as '" +
                        p.stem().string() + "'");
    return real;
}


Repository::ScanResult Repository::scan(Registry& registry) {
    const std::string& dir = dir_;
    ScanResult r;
    std::error_code ec;
    std::map<std::string, int> files_of;  // name -> its model files: one of each name is served
    for (const auto& entry : fs::directory_iterator(dir, ec))
        if (is_model_file(entry.path())) ++files_of[entry.path().stem().string()];
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
        if (!is_model_file(entry.path()) || !entry.is_regular_file()) continue;
        // absolute: path_in_repository takes a relative path from the repository, and entry paths of a relative
        // repository (models/repo) already start with it
        const std::string name = entry.path().stem().string(), path = fs::absolute(entry.path()).string();
        // each file state is tried once: a broken file is reported once, not every scan
        const Stamp stamp{entry.last_write_time(ec), entry.file_size(ec)};
        if (ec || seen_[path] == stamp) continue;
        seen_[path] = stamp;
        try {
            if (files_of[name] > 1)
                throw Error("both " + name + ".safetensors and " + name + ".pt are in " + dir +
                            ": a model has one file; neither is loaded until one is removed");
            const std::string real = path_in_repository(dir, path);  // a symlink out of the repository is not served
            const auto old = registry.get(name);
            if (old && old->path == real && old->version == content_hash(real)) continue;
            registry.load(name, real);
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
