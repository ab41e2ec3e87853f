// control.cpp - model-control commands.
#include "control.h"

#include <filesystem>

namespace lit::server {

namespace fs = std::filesystem;

namespace {

// what a LOAD opens: the model's own file again (no path, or that same file), which may be an operator-configured
// checkpoint outside the repository; anything else only from inside the repository (docs/serving.md).
std::string checkpoint_to_load(const std::string& repository, const std::string& name, const Model* old,
                               const std::string& path) {
    std::error_code ec;
    if (old && (path.empty() || fs::equivalent(path, old->path, ec))) {
        // a repository file is checked again: it may have been replaced by a symlink pointing out
        const fs::path root = repository.empty() ? fs::path() : fs::canonical(repository, ec);
        return !repository.empty() && !ec && path_inside(root, old->path) ? path_in_repository(repository, old->path)
                                                                          : old->path;
    }
    const std::string own = name + ".safetensors";
    std::string real;
    try {
        real = path_in_repository(repository, path.empty() ? own : path);
    } catch (const Error& e) {
        if (repository.empty() || path.empty()) throw;
        // say how to serve it: the repository only takes files under the model's own name
        throw Error(std::string(e.what()) + "; copy it in under the model's name first (cp " + path + " " +
                    repository + "/." + own + ".part && mv " + repository + "/." + own + ".part " + repository + "/" +
                    own + "), then load " + name + " without --path");
    }
    // the repository serves each of its top-level .safetensors files as the model of that file's name: loading
    // one under another name would serve it twice (files in subfolders, or of other extensions, are not scanned)
    const fs::path root = fs::canonical(repository);
    for (fs::path p : {fs::path(real), (fs::path(path).is_absolute() ? fs::path(path) : root / path).lexically_normal()})
        if (p.parent_path() == root && p.extension() == ".safetensors" && p.filename() != own)
            throw Error(path + " is served by the repository as model '" + p.stem().string() + "'; to serve it as '" +
                        name + "', move it to " + repository + "/" + own + " (mv is atomic), or load it as '" +
                        p.stem().string() + "'");
    return real;
}

}  // namespace

msg::ControlReply handle_control(Registry& registry, const std::string& repository, const msg::ControlRequest& rq,
                                 bool& changed) {
    msg::ControlReply r;
    r.client_id(rq.client_id());
    r.request_id(rq.request_id());
    r.status(msg::OK);
    changed = false;
    switch (rq.op()) {
        case msg::LIST: break;
        case msg::LOAD: {
            try {
                if (auto problem = model_name_problem(rq.model()); !problem.empty()) throw Error(problem);
                const auto old = registry.get(rq.model());
                const auto m = registry.load(rq.model(), checkpoint_to_load(repository, rq.model(), old.get(), rq.path()));
                changed = true;
                r.message(old ? "swapped " + m->name + " " + old->version + " -> " + m->version
                              : "loaded " + m->name + " " + m->version);
            } catch (const std::exception& e) {
                r.status(msg::INVALID_ARGUMENT);
                r.message(std::string("refused, the old version keeps serving: ") + e.what());
            }
            break;
        }
        case msg::UNLOAD:
            if (registry.unload(rq.model())) {
                changed = true;
                r.message("unloaded " + rq.model());
            } else {
                r.status(msg::UNKNOWN_MODEL);
                r.message("unknown model '" + rq.model() + "'");
            }
            break;
        default:
            r.status(msg::INVALID_ARGUMENT);
            r.message("unknown control op " + std::to_string(int(rq.op())));
    }
    r.models(registry.infos());
    return r;
}

}  // namespace lit::server
