// control.h - model control: commands (list, load or swap, unload) answered from the registry, and the watch of the
// model repository. All of it runs on the server's one control thread.
#pragma once

#include "repository.h"

#include <deque>
#include <map>
#include <string>
#include <utility>

namespace lit::server {

// runs one command; a load that fails leaves the old version serving and answers INVALID_ARGUMENT.
// changed is set when the set of served models or versions changed (the caller republishes metadata).
msg::ControlReply handle_control(Registry& registry, const std::string& repository, const msg::ControlRequest& request,
                                 bool& changed);

class Controller {
public:
    // repository may be empty (no repository); watch: rescan it on watch()
    Controller(Registry& registry, const std::string& repository, bool watch);

    // one command; a resent copy of one already run (same client and request id, among the last 256) gets the first
    // reply again and runs nothing. changed as handle_control's.
    msg::ControlReply run(const msg::ControlRequest& command, bool& changed);
    // loads the repository's models at start-up, refusals logged; true if any loaded
    bool load_repository();
    // with watching on, loads what changed in the repository since the last scan; true if anything was swapped
    bool watch();
    bool watching() const { return watch_; }

private:
    bool scan(const char* refused_prefix, bool log_loaded);

    Registry& registry_;
    Repository repository_;
    const bool watch_;
    static constexpr size_t max_answered = 256;
    std::map<std::pair<std::string, uint64_t>, msg::ControlReply> answered_;
    std::deque<std::pair<std::string, uint64_t>> answered_order_;
};

}  // namespace lit::server
