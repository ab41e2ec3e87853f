// request.cpp - ModelInfo of a loaded model and Request -> Observation (request.h).
#include "request.h"

namespace lit::server {

namespace {

ImageEncoding encoding_of(msg::Encoding e) {
    return e == msg::JPEG ? ImageEncoding::jpeg : e == msg::PNG ? ImageEncoding::png : ImageEncoding::raw_rgb8;
}

}  // namespace

msg::ModelInfo model_info(const std::string& name, const std::string& version, const ModelShape& c) {
    msg::ModelInfo m;
    m.name(name);
    m.version(version);
    m.cameras(c.cameras);
    m.image_size(uint32_t(c.image_size));
    m.state_dim(uint32_t(c.state_dim));
    m.action_dim(uint32_t(c.action_dim));
    m.horizon(uint32_t(c.horizon));
    return m;
}

bool addressed_elsewhere(const msg::Request& r, const std::string& server_id) {
    return !r.server_id().empty() && r.server_id() != server_id;
}

bool is_ping(const msg::Request& r) { return r.images().empty() && r.state().empty() && r.instruction().empty(); }

Observation observation_of(const msg::Request& r) {
    Observation o;
    for (const auto& img : r.images())
        o.images.push_back({img.camera(), encoding_of(img.encoding()), int(img.width()), int(img.height()),
                            std::span<const uint8_t>(img.data())});
    o.instruction = r.instruction();
    o.state = r.state();
    o.seed = r.seed();
    return o;
}

}  // namespace lit::server
