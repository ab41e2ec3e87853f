// fastdds_types.cpp - fastddsgen's TopicDataTypes, made safe for untrusted payloads (fastdds_types.h).
#include "fastdds_types.h"

#include "fastdds/litPubSubTypes.h"

namespace lit::wire {
namespace {

template <class Base> class Checked final : public Base {
public:
    bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override {
        try {
            return Base::deserialize(payload, data);
        } catch (...) {  // eprosima::fastcdr::exception::BadParamException (bad encapsulation), bad_alloc
            return false;   // the reader drops the sample
        }
    }
};

}  // namespace

eprosima::fastdds::dds::TopicDataType* make_fastdds_type(Topic t) {
    switch (t) {
        case Topic::policy_request: return new Checked<msg::RequestPubSubType>();
        case Topic::policy_reply: return new Checked<msg::ReplyPubSubType>();
        case Topic::control_request: return new Checked<msg::ControlRequestPubSubType>();
        case Topic::control_reply: return new Checked<msg::ControlReplyPubSubType>();
        case Topic::metadata: return new Checked<msg::MetadataPubSubType>();
        case Topic::status: return new Checked<msg::ServerStatusPubSubType>();
    }
    return nullptr;
}

}  // namespace lit::wire
