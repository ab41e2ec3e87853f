// control.cpp - model-control commands, their replies for resent copies, and the repository watch.
#include "control.h"

#include "lit/quote.h"

#include <spdlog/spdlog.h>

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
            try {
                if (auto problem = model_name_problem(rq.model()); !problem.empty()) throw Error(problem);
                const auto old = registry.get(rq.model());
                const auto m =
                    registry.load(rq.model(), checkpoint_to_load(repository, rq.model(), registry.file_of(rq.model()), rq.path()));
                changed = true;
                r.message(old ? "swapped " + m->name + " " + old->version + " -> " + m->version
                              : "loaded " + m->name + " " + m->version);
            } catch (const std::exception& e) {
                r.status(msg::INVALID_ARGUMENT);
                const bool serving = !rq.model().empty() && registry.get(rq.model());  // "" would be the default
                r.message(std::string(serving ? "refused, the old version keeps serving: " : "refused: ") + e.what());
            }
            break;
        }
        case msg::UNLOAD:
            if (registry.unload(rq.model())) {
                changed = true;
                r.message("unloaded " + rq.model());
            } else {
                r.status(msg::UNKNOWN_MODEL);
                r.message("unknown model " + quote(rq.model()));
            }
            break;
        default:
            r.status(msg::INVALID_ARGUMENT);
            r.message("unknown control op " + std::to_string(int(rq.op())));
    }
    r.models(registry.infos());
    return r;
}

Controller::Controller(Registry& registry, const std::string& repository, bool watch)
    : registry_(registry), repository_(repository), watch_(watch && !repository.empty()) {}

msg::ControlReply Controller::run(const msg::ControlRequest& c, bool& changed) {
    changed = false;
    // clients resend a command until it is answered: a copy already run gets the same reply again, so a resent
    // unload or swap is not run twice (a second unload would answer UNKNOWN_MODEL)
    const auto key = std::make_pair(c.client_id(), c.request_id());
    if (auto done = answered_.find(key); done != answered_.end()) return done->second;
    msg::ControlReply r = handle_control(registry_, repository_.dir(), c, changed);
    answered_.emplace(key, r);
    answered_order_.push_back(key);
    if (answered_order_.size() > max_answered) {
        answered_.erase(answered_order_.front());
        answered_order_.pop_front();
    }
    // clients ping with LIST while they connect: only changes are worth an info line
    if (c.op() == msg::LIST) spdlog::debug("control from {}: list", quote(c.client_id()));
    else spdlog::info("control from {}: {}", quote(c.client_id()), r.message());
    return r;
}

bool Controller::scan(const char* refused_prefix, bool log_loaded) {
    if (repository_.dir().empty()) return false;
    const auto scan = repository_.scan(registry_);
    for (const auto& e : scan.errors) spdlog::error("{}: {}", refused_prefix, e);
    if (log_loaded)
        for (const auto& name : scan.loaded) spdlog::info("watch: now serving {} version {}", name, registry_.get(name)->version);
    return !scan.loaded.empty();
}

// start-up: the server logs what it serves once everything is loaded
bool Controller::load_repository() { return scan("model refused", false); }

bool Controller::watch() { return watch_ && scan("changed checkpoint refused, old version keeps serving", true); }

}  // namespace lit::server
