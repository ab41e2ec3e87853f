// openpi.cpp - msgpack frames of openpi's protocol <-> Request / Reply (openpi.h).
#include "lit/openpi.h"

#include <msgpack.hpp>

#include <algorithm>
#include <cstring>

namespace lit::openpi {

namespace {

using Packer = msgpack::packer<msgpack::sbuffer>;

// msgpack_numpy writes its own keys as bin, Python str keys are str: both name a key
bool text_of(const msgpack::object& o, std::string_view& out) {
    if (o.type == msgpack::type::STR) out = {o.via.str.ptr, o.via.str.size};
    else if (o.type == msgpack::type::BIN) out = {o.via.bin.ptr, o.via.bin.size};
    else return false;
    return true;
}

const msgpack::object* find(const msgpack::object& map, std::string_view key) {
    for (uint32_t i = 0; i < map.via.map.size; ++i) {
        std::string_view k;
        if (text_of(map.via.map.ptr[i].key, k) && k == key) return &map.via.map.ptr[i].val;
    }
    return nullptr;
}

// a numpy array as msgpack_numpy packs it: little-endian (or byte-sized) dtype, C-order bytes
struct Array {
    char kind = 0;  // numpy's dtype kind: 'u', 'i', 'f', 'b'
    size_t itemsize = 0;
    std::vector<size_t> shape;
    std::string_view data;
    size_t count() const {
        size_t n = 1;
        for (size_t d : shape) n *= d;
        return n;
    }
};

Array array_of(const msgpack::object& o, const std::string& key) {
    const auto bad = [&](const std::string& why) { return FrameError(key + ": " + why); };
    if (o.type != msgpack::type::MAP || !find(o, "__ndarray__"))
        throw bad("expected a numpy array (msgpack_numpy's {__ndarray__, data, dtype, shape})");
    const msgpack::object *data = find(o, "data"), *dtype = find(o, "dtype"), *shape = find(o, "shape");
    std::string_view dt, bytes;
    if (!data || !text_of(*data, bytes)) throw bad("array without its 'data' bytes");
    if (!dtype || !text_of(*dtype, dt) || dt.size() < 3) throw bad("array without a numpy 'dtype' string");
    if (!shape || shape->type != msgpack::type::ARRAY) throw bad("array without a 'shape' list");
    Array a;
    if (dt[0] == '>') throw bad("big-endian dtype '" + std::string(dt) + "'; send little-endian arrays");
    a.kind = dt[1];
    a.itemsize = size_t(std::strtoul(std::string(dt.substr(2)).c_str(), nullptr, 10));
    const bool known = ((a.kind == 'u' || a.kind == 'i') && (a.itemsize == 1 || a.itemsize == 2 || a.itemsize == 4 ||
                                                             a.itemsize == 8)) ||
                       (a.kind == 'f' && (a.itemsize == 4 || a.itemsize == 8)) || (a.kind == 'b' && a.itemsize == 1);
    if (!known) throw bad("unsupported dtype '" + std::string(dt) + "'");
    for (uint32_t i = 0; i < shape->via.array.size; ++i) {
        const msgpack::object& d = shape->via.array.ptr[i];
        if (d.type != msgpack::type::POSITIVE_INTEGER || d.via.u64 > (1u << 30)) throw bad("shape holds a bad dimension");
        a.shape.push_back(size_t(d.via.u64));
    }
    if (a.shape.size() > 4) throw bad("more than 4 dimensions");
    a.data = bytes;
    if (a.count() * a.itemsize != bytes.size())
        throw bad(std::to_string(bytes.size()) + " data bytes for shape and dtype needing " +
                  std::to_string(a.count() * a.itemsize));
    return a;
}

// element i of a numeric array as a float
float element(const Array& a, size_t i) {
    const char* p = a.data.data() + i * a.itemsize;
    auto load = [p](auto v) {
        std::memcpy(&v, p, sizeof v);
        return float(v);
    };
    switch (a.kind) {
        case 'f': return a.itemsize == 4 ? load(float{}) : load(double{});
        case 'u': return a.itemsize == 1 ? load(uint8_t{}) : a.itemsize == 2 ? load(uint16_t{}) : a.itemsize == 4 ? load(uint32_t{}) : load(uint64_t{});
        default: return a.itemsize == 1 ? load(int8_t{}) : a.itemsize == 2 ? load(int16_t{}) : a.itemsize == 4 ? load(int32_t{}) : load(int64_t{});
    }
}

msg::Image image_of(const Array& a, const std::string& key, const std::string& camera) {
    if (a.kind != 'u' || a.itemsize != 1) throw FrameError(key + ": images must be uint8 arrays");
    if (a.shape.size() != 3 || (a.shape[2] != 3 && a.shape[0] != 3))
        throw FrameError(key + ": images must have shape (H, W, 3) or (3, H, W)");
    msg::Image img;
    img.camera(camera);
    img.encoding(msg::RAW_RGB8);
    const auto* src = reinterpret_cast<const uint8_t*>(a.data.data());
    if (a.shape[2] == 3) {  // HWC, as the engine takes it
        img.height(uint32_t(a.shape[0]));
        img.width(uint32_t(a.shape[1]));
        img.data(std::vector<uint8_t>(src, src + a.data.size()));
    } else {  // CHW -> HWC
        const size_t h = a.shape[1], w = a.shape[2];
        img.height(uint32_t(h));
        img.width(uint32_t(w));
        std::vector<uint8_t> hwc(a.data.size());
        for (size_t c = 0; c < 3; ++c)
            for (size_t p = 0; p < h * w; ++p) hwc[p * 3 + c] = src[c * h * w + p];
        img.data(std::move(hwc));
    }
    return img;
}

void pack_text(Packer& pk, std::string_view s) {
    pk.pack_str(uint32_t(s.size()));
    pk.pack_str_body(s.data(), uint32_t(s.size()));
}

void pack_bin_key(Packer& pk, std::string_view s) {  // msgpack_numpy's keys are bytes
    pk.pack_bin(uint32_t(s.size()));
    pk.pack_bin_body(s.data(), uint32_t(s.size()));
}

// a float32 numpy array of shape `shape` (msgpack_numpy's layout, so the client gets an ndarray back)
void pack_f32(Packer& pk, const std::vector<float>& v, const std::vector<size_t>& shape) {
    pk.pack_map(4);
    pack_bin_key(pk, "__ndarray__");
    pk.pack_true();
    pack_bin_key(pk, "data");
    pk.pack_bin(uint32_t(v.size() * sizeof(float)));
    pk.pack_bin_body(reinterpret_cast<const char*>(v.data()), uint32_t(v.size() * sizeof(float)));
    pack_bin_key(pk, "dtype");
    pack_text(pk, "<f4");
    pack_bin_key(pk, "shape");
    pk.pack_array(uint32_t(shape.size()));
    for (size_t d : shape) pk.pack(uint64_t(d));
}

std::string bytes_of(const msgpack::sbuffer& b) { return {b.data(), b.size()}; }

// a frame's msgpack map; its strings and bins point into `frame`, which must outlive the handle
msgpack::object_handle unpack_map(std::string_view frame, const char* what) {
    msgpack::object_handle handle;
    try {
        // bounds against hostile frames: no deep nesting, no huge counts (each element costs memory up front)
        const msgpack::unpack_limit limits(/*array*/ 1024, /*map*/ 1024, /*str*/ 1u << 20, /*bin*/ 64u << 20,
                                           /*ext*/ 0, /*depth*/ 8);
        handle = msgpack::unpack(frame.data(), frame.size(), [](msgpack::type::object_type, size_t, void*) { return true; },
                                 nullptr, limits);
    } catch (const std::exception& e) {
        throw FrameError(std::string("not a msgpack frame (") + e.what() + ")");
    }
    if (handle.get().type != msgpack::type::MAP) throw FrameError(std::string(what) + " must be a msgpack map");
    return handle;
}

std::string text_at(const msgpack::object& map, const char* key) {
    std::string_view v;
    const auto* o = find(map, key);
    return o && text_of(*o, v) ? std::string(v) : std::string();
}

double number_at(const msgpack::object& map, const char* key) {
    const auto* o = find(map, key);
    if (!o) return 0;
    switch (o->type) {
        case msgpack::type::FLOAT32:
        case msgpack::type::FLOAT64: return o->via.f64;
        case msgpack::type::POSITIVE_INTEGER: return double(o->via.u64);
        case msgpack::type::NEGATIVE_INTEGER: return double(o->via.i64);
        default: return 0;
    }
}

std::vector<float> floats_of(const Array& a) {
    std::vector<float> v(a.count());
    for (size_t i = 0; i < v.size(); ++i) v[i] = element(a, i);
    return v;
}

void pack_u8_image(Packer& pk, const msg::Image& img) {
    pk.pack_map(4);
    pack_bin_key(pk, "__ndarray__");
    pk.pack_true();
    pack_bin_key(pk, "data");
    pk.pack_bin(uint32_t(img.data().size()));
    pk.pack_bin_body(reinterpret_cast<const char*>(img.data().data()), uint32_t(img.data().size()));
    pack_bin_key(pk, "dtype");
    pack_text(pk, "|u1");
    pack_bin_key(pk, "shape");
    pk.pack_array(3);
    pk.pack(img.height());
    pk.pack(img.width());
    pk.pack(3);
}

}  // namespace

Frame decode_frame(std::string_view frame, const Keys& keys) {
    const msgpack::object_handle handle = unpack_map(frame, "an observation frame");
    const msgpack::object& obs = handle.get();

    Frame out;
    if (const auto* ctrl = find(obs, "__ctrl__")) {
        std::string_view name;
        if (!text_of(*ctrl, name) || name.empty()) throw FrameError("__ctrl__: expected the control's name");
        out.control = std::string(name);
        return out;
    }
    msg::Request& r = out.request;
    for (const auto& [key, camera] : keys.images)
        if (const auto* v = find(obs, key)) r.images().push_back(image_of(array_of(*v, key), key, camera));
    if (const auto* v = find(obs, keys.state)) {
        const Array a = array_of(*v, keys.state);
        if (a.kind == 'b') throw FrameError(keys.state + ": a state must be numbers, not booleans");
        r.state(floats_of(a));
    }
    if (const auto* v = find(obs, keys.instruction)) {
        std::string_view text;
        if (!text_of(*v, text)) throw FrameError(keys.instruction + ": expected a string");
        r.instruction(std::string(text));
    }
    if (const auto* v = find(obs, "seed")) {
        if (v->type != msgpack::type::POSITIVE_INTEGER) throw FrameError("seed: expected a non-negative integer");
        r.seed(v->via.u64);
        out.has_seed = true;
    }
    if (r.images().empty() && r.state().empty() && r.instruction().empty()) {
        std::string expected;
        for (const auto& [key, camera] : keys.images) expected += key + ", ";
        throw FrameError("the observation holds none of the keys this server maps: " + expected + keys.state + ", " +
                          keys.instruction);
    }
    return out;
}

std::string encode_reply(const msg::Reply& r, double server_ms, double prev_total_ms) {
    msgpack::sbuffer buf;
    Packer pk(&buf);
    const bool pose = !r.goal_pose().empty(), warning = !r.message().empty();
    pk.pack_map(6 + pose + warning);
    pack_text(pk, "actions");
    pack_f32(pk, r.actions(), {r.horizon(), r.action_dim()});
    if (pose) {
        pack_text(pk, "goal_pose");
        pack_f32(pk, r.goal_pose(), {r.goal_pose().size()});
    }
    pack_text(pk, "model");
    pack_text(pk, r.model());
    pack_text(pk, "version");
    pack_text(pk, r.version());
    pack_text(pk, "server_id");
    pack_text(pk, r.server_id());
    if (warning) {
        pack_text(pk, "warning");
        pack_text(pk, r.message());
    }
    pack_text(pk, "server_timing");
    pk.pack_map(4 + (prev_total_ms >= 0));
    pack_text(pk, "infer_ms");
    pk.pack_double(server_ms);
    pack_text(pk, "queue_ms");
    pk.pack_double(r.timings().queue_ms());
    pack_text(pk, "preprocess_ms");
    pk.pack_double(r.timings().preprocess_ms());
    pack_text(pk, "batch_size");
    pk.pack(uint32_t(r.timings().batch_size()));
    if (prev_total_ms >= 0) {
        pack_text(pk, "prev_total_ms");
        pk.pack_double(prev_total_ms);
    }
    pack_text(pk, "policy_timing");
    pk.pack_map(1);
    pack_text(pk, "infer_ms");
    pk.pack_double(r.timings().inference_ms());
    return bytes_of(buf);
}

std::string error_text(const msg::Reply& r) { return std::string(wire::to_string(r.status())) + ": " + r.message(); }

std::string encode_metadata(const msg::ModelInfo& m, const std::string& server_id, const Keys& keys) {
    msgpack::sbuffer buf;
    Packer pk(&buf);
    pk.pack_map(10);
    pack_text(pk, "server");
    pack_text(pk, "lit-serve");
    pack_text(pk, "server_id");
    pack_text(pk, server_id);
    pack_text(pk, "model");
    pack_text(pk, m.name());
    pack_text(pk, "version");
    pack_text(pk, m.version());
    pack_text(pk, "cameras");
    pk.pack_array(uint32_t(m.cameras().size()));
    for (const auto& c : m.cameras()) pack_text(pk, c);
    pack_text(pk, "image_size");
    pk.pack(m.image_size());
    pack_text(pk, "state_dim");
    pk.pack(m.state_dim());
    pack_text(pk, "action_dim");
    pk.pack(m.action_dim());
    pack_text(pk, "action_horizon");
    pk.pack(m.horizon());
    pack_text(pk, "keys");  // the observation keys this connection reads, and what each feeds
    pk.pack_map(uint32_t(keys.images.size() + 2));
    for (const auto& [key, camera] : keys.images) {
        pack_text(pk, key);
        pack_text(pk, "image:" + camera);
    }
    pack_text(pk, keys.state);
    pack_text(pk, "state");
    pack_text(pk, keys.instruction);
    pack_text(pk, "instruction");
    return bytes_of(buf);
}

std::string encode_ack(const std::string& control) {
    msgpack::sbuffer buf;
    Packer pk(&buf);
    pk.pack_map(1);
    pack_text(pk, "__ack__");
    pack_text(pk, control);
    return bytes_of(buf);
}

std::string encode_observation(const msg::Request& r, const Keys& keys, bool with_seed) {
    msgpack::sbuffer buf;
    Packer pk(&buf);
    pk.pack_map(uint32_t(r.images().size() + 2 + with_seed));
    for (const auto& img : r.images()) {
        const auto key = std::find_if(keys.images.begin(), keys.images.end(), [&](const auto& k) { return k.second == img.camera(); });
        if (key == keys.images.end()) throw FrameError("camera '" + img.camera() + "' has no openpi key");
        if (img.encoding() != msg::RAW_RGB8) throw FrameError("camera '" + img.camera() + "': openpi sends raw RGB8 arrays");
        pack_text(pk, key->first);
        pack_u8_image(pk, img);
    }
    pack_text(pk, keys.state);
    pack_f32(pk, r.state(), {r.state().size()});
    pack_text(pk, keys.instruction);
    pack_text(pk, r.instruction());
    if (with_seed) {
        pack_text(pk, "seed");
        pk.pack(uint64_t(r.seed()));
    }
    return bytes_of(buf);
}

msg::Reply decode_reply(std::string_view frame) {
    const msgpack::object_handle handle = unpack_map(frame, "a reply frame");
    const msgpack::object& m = handle.get();
    const auto* actions = find(m, "actions");
    if (!actions) throw FrameError("a reply without 'actions'");
    const Array a = array_of(*actions, "actions");
    if (a.shape.size() != 2 || a.kind != 'f') throw FrameError("actions: expected a float (horizon, action_dim) array");
    msg::Reply r;
    r.status(msg::OK);
    r.horizon(uint32_t(a.shape[0]));
    r.action_dim(uint32_t(a.shape[1]));
    r.actions(floats_of(a));
    if (const auto* g = find(m, "goal_pose")) r.goal_pose(floats_of(array_of(*g, "goal_pose")));
    r.model(text_at(m, "model"));
    r.version(text_at(m, "version"));
    r.server_id(text_at(m, "server_id"));
    r.message(text_at(m, "warning"));
    if (const auto* t = find(m, "server_timing"); t && t->type == msgpack::type::MAP) {
        r.timings().queue_ms(number_at(*t, "queue_ms"));
        r.timings().preprocess_ms(number_at(*t, "preprocess_ms"));
        r.timings().batch_size(uint32_t(number_at(*t, "batch_size")));
    }
    if (const auto* t = find(m, "policy_timing"); t && t->type == msgpack::type::MAP)
        r.timings().inference_ms(number_at(*t, "infer_ms"));
    return r;
}

msg::ModelInfo decode_metadata(std::string_view frame) {
    const msgpack::object_handle handle = unpack_map(frame, "a metadata frame");
    const msgpack::object& m = handle.get();
    msg::ModelInfo info;
    info.name(text_at(m, "model"));
    info.version(text_at(m, "version"));
    if (const auto* c = find(m, "cameras"); c && c->type == msgpack::type::ARRAY)
        for (uint32_t i = 0; i < c->via.array.size; ++i) {
            std::string_view name;
            if (text_of(c->via.array.ptr[i], name)) info.cameras().emplace_back(name);
        }
    info.image_size(uint32_t(number_at(m, "image_size")));
    info.state_dim(uint32_t(number_at(m, "state_dim")));
    info.action_dim(uint32_t(number_at(m, "action_dim")));
    info.horizon(uint32_t(number_at(m, "action_horizon")));
    return info;
}

}  // namespace lit::openpi
