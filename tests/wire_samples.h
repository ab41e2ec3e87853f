// wire_samples.h - one sample of every IDL type with every field set (distinct values, several elements per
// sequence, nested structs), written against the accessors of the IDL's C++ mapping only, so the same code fills
// lit/msg.h's classes and fastddsgen's (which made the golden bytes in tests/data/wire/, see test_wire.cpp).
// Include it after the lit::msg classes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace wire_samples {

inline lit::msg::ModelInfo model_info(int k) {
    lit::msg::ModelInfo m;
    const std::string n = std::to_string(k);
    m.name("model-" + n);
    m.version("v100" + n);
    m.cameras({"agentview", "wrist" + n});
    m.image_size(64 + k), m.state_dim(8 + k), m.action_dim(7), m.horizon(16 + k);
    return m;
}

inline lit::msg::Request request() {
    lit::msg::Request r;
    r.client_id("robot-7");
    r.request_id(0x0102030405060708ull);
    r.server_id("replica-b");
    r.model("default");
    for (int k = 0; k < 2; ++k) {
        lit::msg::Image img;
        img.camera(k ? "wrist" : "agentview");
        img.encoding(k ? lit::msg::PNG : lit::msg::RAW_RGB8);
        img.width(3 + k), img.height(2);
        std::vector<uint8_t> px;
        for (int i = 0; i < (3 + k) * 2 * 3 + k; ++i) px.push_back(uint8_t(i * 37 + k));  // odd length: padding
        img.data(px);
        r.images().push_back(img);
    }
    r.state({0.5f, -1.25f, 3.0f});
    r.instruction("pick up the red cube");
    r.deadline_ns(-123456789012345ll);
    r.seed(0xfedcba9876543210ull);
    return r;
}

inline lit::msg::Reply reply() {
    lit::msg::Reply r;
    r.client_id("robot-7");
    r.request_id(42);
    r.server_id("replica-b");
    r.status(lit::msg::DEADLINE_EXCEEDED);
    r.message("odd-length");
    r.model("default");
    r.version("0123456789abcdef");
    r.horizon(2), r.action_dim(3);
    r.actions({1.f, 2.f, 3.f, -4.f, 5.5f, 6.f});
    r.goal_pose({0.1f, 0.2f, 0.3f, 1.f, 0.f, 0.f, 0.f, 0.04f});
    r.timings().queue_ms(1.5), r.timings().preprocess_ms(0.25);
    r.timings().inference_ms(7.125), r.timings().batch_size(9);
    r.requester({0x01, 0x0f, 0x2a, 0x00, 0x10, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70, 0x80, 0x00, 0x00, 0x12, 0x03});
    return r;
}

inline lit::msg::Metadata metadata() {
    lit::msg::Metadata m;
    m.server_id("replica-b");
    m.default_model("model-0");
    m.models({model_info(0), model_info(1)});
    return m;
}

inline lit::msg::ServerStatus status() {
    lit::msg::ServerStatus s;
    s.server_id("replica-b");
    s.stamp_ns(1766000000123456789ull);
    s.queue_depth(3), s.max_queue_size(1024);
    s.mean_batch_size(2.5), s.p50_ms(4.25), s.p90_ms(8.5), s.p99_ms(17.75);
    s.counts({10, 0, 2, 3, 0, 1});
    s.models({model_info(2)});
    return s;
}

inline lit::msg::ControlRequest control_request() {
    lit::msg::ControlRequest c;
    c.client_id("admin");
    c.request_id(77);
    c.op(lit::msg::LOAD);
    c.model("small");
    c.path("models/small.safetensors");
    return c;
}

inline lit::msg::ControlReply control_reply() {
    lit::msg::ControlReply c;
    c.client_id("admin");
    c.request_id(77);
    c.server_id("replica-a");
    c.status(lit::msg::UNKNOWN_MODEL);
    c.message("no model 'x'");
    c.models({model_info(3), model_info(4), model_info(5)});
    return c;
}

}  // namespace wire_samples
