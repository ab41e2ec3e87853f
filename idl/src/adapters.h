// adapters.h - the vendor adapters behind Participant::create (wire.cpp). Internal to lit_wire: each exists only
// where its vendor is built (LIT_WITH_FASTDDS, LIT_WITH_CYCLONE), so the public wire.h does not name them.
#pragma once

#include "lit/wire.h"

#include <memory>

namespace lit::wire {

std::shared_ptr<Participant> make_fastdds_participant(const Options& options);
std::shared_ptr<Participant> make_cyclone_participant(const Options& options);
void flush_fastdds_logs();

}  // namespace lit::wire
