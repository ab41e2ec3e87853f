// fastdds_types.h - the Fast DDS TopicDataType of each topic, as the Fast DDS adapter registers it.
// Internal to lit_wire; the request fuzz target (tests/fuzz/fuzz_request.cpp) uses it to deserialize
// untrusted bytes exactly as a lit-server reader does.
#pragma once

#include "lit/wire.h"

namespace eprosima::fastdds::dds {
class TopicDataType;
}

namespace lit::wire {

// a new TopicDataType for the topic's samples, lit/msg.h's classes (the caller owns it). Its deserialize()
// returns false for any payload that is not a valid sample and throws nothing: an exception out of it would
// cross Fast DDS's take() and the reader's listener thread and terminate the process, so that one malformed
// DATA packet from anyone on the domain would stop lit-server.
eprosima::fastdds::dds::TopicDataType* make_fastdds_type(Topic t);

}  // namespace lit::wire
