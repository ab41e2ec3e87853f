// control.cpp - model-control commands.
#include "control.h"

#include <filesystem>

namespace lit::server {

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
            // no path: reload the model's current file, else <repository>/<name>.safetensors
            std::string path = rq.path();
            if (path.empty()) {
                if (auto m = registry.get(rq.model())) path = m->path;
                else if (!repository.empty())
                    path = (std::filesystem::path(repository) / (rq.model() + ".safetensors")).string();
            }
            if (rq.model().empty() || path.empty()) {
                r.status(msg::INVALID_ARGUMENT);
                r.message("load needs a model name, and a path unless the model is known");
                break;
            }
            try {
                const auto old = registry.get(rq.model());
                const auto m = registry.load(rq.model(), path);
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
