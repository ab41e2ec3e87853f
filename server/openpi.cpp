// openpi.cpp - msgpack frames of openpi's protocol <-> Request / Reply (openpi.h).
#include "openpi.h"

#include <msgpack.hpp>

#include <cstring>

namespace lit::server {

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
    const auto bad = [&](const std::string& why) { return OpenpiError(key + ": " + why); };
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
    if (a.kind != 'u' || a.itemsize != 1) throw OpenpiError(key + ": images must be uint8 arrays");
    if (a.shape.size() != 3 || (a.shape[2] != 3 && a.shape[0] != 3))
        throw OpenpiError(key + ": images must have shape (H, W, 3) or (3, H, W)");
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

}  // namespace

OpenpiFrame decode_frame(std::string_view frame, const OpenpiKeys& keys) {
    msgpack::object_handle handle;
    try {
        // bounds against hostile frames: no deep nesting, no huge counts (each element costs memory up front)
        const msgpack::unpack_limit limits(/*array*/ 1024, /*map*/ 1024, /*str*/ 1u << 20, /*bin*/ 64u << 20,
                                           /*ext*/ 0, /*depth*/ 8);
        handle = msgpack::unpack(frame.data(), frame.size(), [](msgpack::type::object_type, size_t, void*) { return true; },
                                 nullptr, limits);
    } catch (const std::exception& e) {
        throw OpenpiError(std::string("not a msgpack frame (") + e.what() + ")");
    }
    const msgpack::object& obs = handle.get();
    if (obs.type != msgpack::type::MAP) throw OpenpiError("an observation frame must be a msgpack map");

    OpenpiFrame out;
    if (const auto* ctrl = find(obs, "__ctrl__")) {
        std::string_view name;
        if (!text_of(*ctrl, name) || name.empty()) throw OpenpiError("__ctrl__: expected the control's name");
        out.control = std::string(name);
        return out;
    }
    msg::Request& r = out.request;
    for (const auto& [key, camera] : keys.images)
        if (const auto* v = find(obs, key)) r.images().push_back(image_of(array_of(*v, key), key, camera));
    if (const auto* v = find(obs, keys.state)) {
        const Array a = array_of(*v, keys.state);
        if (a.kind == 'b') throw OpenpiError(keys.state + ": a state must be numbers, not booleans");
        std::vector<float> state(a.count());
        for (size_t i = 0; i < state.size(); ++i) state[i] = element(a, i);
        r.state(std::move(state));
    }
    if (const auto* v = find(obs, keys.instruction)) {
        std::string_view text;
        if (!text_of(*v, text)) throw OpenpiError(keys.instruction + ": expected a string");
        r.instruction(std::string(text));
    }
    if (const auto* v = find(obs, "seed")) {
        if (v->type != msgpack::type::POSITIVE_INTEGER) throw OpenpiError("seed: expected a non-negative integer");
        r.seed(v->via.u64);
        out.has_seed = true;
    }
    if (r.images().empty() && r.state().empty() && r.instruction().empty()) {
        std::string expected;
        for (const auto& [key, camera] : keys.images) expected += key + ", ";
        throw OpenpiError("the observation holds none of the keys this server maps: " + expected + keys.state + ", " +
                          keys.instruction);
    }
    return out;
}

std::string encode_reply(const msg::Reply& r, double server_ms, double prev_total_ms) {
    msgpack::sbuffer buf;
    Packer pk(&buf);
    const bool pose = !r.goal_pose().empty(), warning = !r.message().empty();
    pk.pack_map(5 + pose + warning);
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

std::string encode_metadata(const msg::ModelInfo& m, const std::string& server_id, const OpenpiKeys& keys) {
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

}  // namespace lit::server
