// openpi.h - openpi's WebSocket policy protocol as data: frames <-> lit's Request and Reply, both directions
// (the server's front end, server/websocket.h, and the client, lit/openpi_client.h).
//
// What openpi_client.WebsocketClientPolicy and its server do (openpi, packages/openpi-client):
//   connect      ws://host:port, optional header "Authorization: Api-Key <key>"; the server sends its
//                metadata first, one binary msgpack frame
//   observation  binary frame, a msgpack map; numpy arrays are maps with *bin* keys (msgpack_numpy):
//                {"__ndarray__": true, "data": bin (C order), "dtype": "<f4" | "|u1" | ..., "shape": [..]}
//   reply        binary frame {"actions": float32 (horizon, action_dim), "server_timing": {...},
//                "policy_timing": {...}}; an error is a text frame instead, which the client raises
//   control      {"__ctrl__": "episode_start" | "episode_end", ...} (newer clients) is answered {"__ack__": name}
// This module only converts, so it is tested without sockets; server/websocket.* and the client carry the frames.
#pragma once

#include "lit/wire.h"

#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lit::openpi {

// openpi observation keys -> the model's inputs. The default is openpi's LIBERO example (examples/libero/main.py).
struct Keys {
    std::vector<std::pair<std::string, std::string>> images{{"observation/image", "agentview"},
                                                            {"observation/wrist_image", "wrist"}};  // key -> camera
    std::string state = "observation/state";
    std::string instruction = "prompt";
};

// a frame that is not a valid observation: the message names the key and what was expected.
struct FrameError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct Frame {
    std::string control;  // non-empty: a "__ctrl__" frame, to be acknowledged, not computed
    msg::Request request;  // otherwise: images (raw RGB8, HWC), state, instruction and seed filled in
    bool has_seed = false;  // the frame carried "seed" (a lit-serve extension; openpi samples fresh noise)
};

// decodes one binary frame. Images are uint8 (H, W, 3), or (3, H, W) as openpi's ALOHA example sends them;
// the state any float or integer array, flattened. Keys the map does not name are ignored (robots send more).
// Throws FrameError.
Frame decode_frame(std::string_view frame, const Keys& keys);

// the reply's binary frame: actions (horizon, action_dim) and goal_pose float32 arrays, model, version, server_id,
// server_timing {infer_ms (arrival to reply), queue_ms, preprocess_ms, batch_size, prev_total_ms when known},
// policy_timing {infer_ms (the batch's forward pass)}, and "warning" when the reply carries one.
std::string encode_reply(const msg::Reply& reply, double server_ms, double prev_total_ms);
// the text frame of a reply that is not OK: "<STATUS>: message".
std::string error_text(const msg::Reply& reply);
// the metadata frame sent on connect: the model a connection is answered by and how its keys map.
std::string encode_metadata(const msg::ModelInfo& model, const std::string& server_id, const Keys& keys);
std::string encode_ack(const std::string& control);

// the client's direction. An observation frame: raw RGB8 images as uint8 (H, W, 3) arrays under their keys, the
// state as float32, the instruction, and the request's seed under "seed" when `with_seed`. Throws FrameError for
// a camera the keys do not map or an image that is not raw RGB8.
std::string encode_observation(const msg::Request& request, const Keys& keys, bool with_seed);
// a reply frame -> Reply (status OK, actions, goal_pose, model, version, timings); throws FrameError.
msg::Reply decode_reply(std::string_view frame);
// the metadata frame -> the model it describes (name, version, cameras, sizes); throws FrameError.
msg::ModelInfo decode_metadata(std::string_view frame);

}  // namespace lit::openpi
