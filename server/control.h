// control.h - model-control commands (list, load or swap, unload), answered from the registry.
#pragma once

#include "registry.h"

namespace lit::server {

// runs one command; a load that fails leaves the old version serving and answers INVALID_ARGUMENT.
// changed is set when the set of served models or versions changed (the caller republishes metadata).
msg::ControlReply handle_control(Registry& registry, const std::string& repository, const msg::ControlRequest& request,
                                 bool& changed);

}  // namespace lit::server
