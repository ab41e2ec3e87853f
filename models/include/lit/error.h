// lit/error.h - the one exception type: every refusal (bad checkpoint, bad config, bad input) names the problem.
#pragma once

#include <stdexcept>

namespace lit {

struct Error : std::runtime_error {
    using std::runtime_error::runtime_error;
};

}  // namespace lit
