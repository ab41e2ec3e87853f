// lit_serve: the client library for Python (pybind11). Images and states are numpy arrays; waiting for a reply
// releases the GIL, so other Python threads (a robot's control loop) keep running.
//
//   import lit_serve, numpy as np
//   client = lit_serve.Client(model="default", vendor="fastdds", domain=0)
//   client.wait_for_server(10.0)
//   r = client.infer(images={"agentview": rgb, "wrist": rgb2}, instruction="put the red cube on the plate",
//                    state=np.zeros(8, np.float32), seed=0)
//   r.actions  # (horizon, action_dim) float32
#include "lit/broker.h"
#include "lit/client.h"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <stdexcept>

namespace py = pybind11;

namespace {

using Image = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;
using Floats = py::array_t<float, py::array::c_style | py::array::forcecast>;

// an Observation borrowing the arrays' bytes: the arrays must outlive its use (they do: the caller holds them)
struct BorrowedObservation {
    std::vector<Image> images;
    std::vector<float> state;
    lit::Observation obs;
};

BorrowedObservation observation(const std::map<std::string, Image>& images, const std::string& instruction,
                                const Floats& state, uint64_t seed) {
    BorrowedObservation b;
    for (const auto& [camera, img] : images) {
        if (img.ndim() != 3 || img.shape(2) != 3)
            throw py::value_error("image '" + camera + "' must be an (H, W, 3) uint8 RGB array");
        b.images.push_back(img);
        b.obs.images.push_back({camera, lit::ImageEncoding::raw_rgb8, int(img.shape(1)), int(img.shape(0)),
                                std::span<const uint8_t>(img.data(), size_t(img.size()))});
    }
    if (state.ndim() != 1) throw py::value_error("state must be a 1-D array");
    b.state.assign(state.data(), state.data() + state.size());
    b.obs.state = b.state;
    b.obs.instruction = instruction;
    b.obs.seed = seed;
    return b;
}

struct Result {
    Floats actions, goal_pose;
    std::string status, message, model, version, server_id;
    double latency_ms = 0, queue_ms = 0, preprocess_ms = 0, inference_ms = 0;
    int attempts = 0, batch_size = 0;
};

// OK -> the chunk as arrays; any other status raises with the server's message
Result result(const lit::InferResult& r) {
    const auto& rep = r.reply;
    if (!r.ok()) throw std::runtime_error(std::string(lit::wire::to_string(rep.status())) + ": " + rep.message());
    Result out;
    out.actions = Floats({py::ssize_t(rep.horizon()), py::ssize_t(rep.action_dim())});
    std::copy(rep.actions().begin(), rep.actions().end(), out.actions.mutable_data());
    out.goal_pose = Floats(py::ssize_t(rep.goal_pose().size()));
    std::copy(rep.goal_pose().begin(), rep.goal_pose().end(), out.goal_pose.mutable_data());
    out.status = lit::wire::to_string(rep.status()), out.message = rep.message(), out.model = rep.model();
    out.version = rep.version(), out.server_id = rep.server_id();
    out.latency_ms = r.latency_ms, out.attempts = r.attempts;
    out.queue_ms = rep.timings().queue_ms(), out.preprocess_ms = rep.timings().preprocess_ms();
    out.inference_ms = rep.timings().inference_ms(), out.batch_size = int(rep.timings().batch_size());
    return out;
}

lit::ClientOptions options(const std::string& model, const std::string& vendor, int domain, double timeout_s,
                           const std::string& fastdds_profiles, const std::string& cyclone_config) {
    lit::ClientOptions o;
    o.dds.vendor = lit::wire::parse_vendor(vendor);
    o.dds.domain = domain;
    o.dds.fastdds_profiles = fastdds_profiles;
    o.dds.cyclone_config = cyclone_config;
    o.model = model;
    o.timeout = std::chrono::milliseconds(int64_t(timeout_s * 1000));
    return o;
}

}  // namespace

PYBIND11_MODULE(lit_serve, m) {
    m.doc() = "lit-serve client: action chunks from a lit-server over DDS (docs/serving.md)";
    py::class_<Result>(m, "Result", "an answered request: the chunk and where its time went")
        .def_readonly("actions", &Result::actions, "(horizon, action_dim) float32, robot units")
        .def_readonly("goal_pose", &Result::goal_pose, "predicted terminal pose g_hat, empty without a pose decoder")
        .def_readonly("status", &Result::status)
        .def_readonly("message", &Result::message, "a warning (unknown words) or empty")
        .def_readonly("model", &Result::model)
        .def_readonly("version", &Result::version, "content hash of the checkpoint that answered")
        .def_readonly("server_id", &Result::server_id)
        .def_readonly("latency_ms", &Result::latency_ms)
        .def_readonly("attempts", &Result::attempts)
        .def_readonly("queue_ms", &Result::queue_ms)
        .def_readonly("preprocess_ms", &Result::preprocess_ms)
        .def_readonly("inference_ms", &Result::inference_ms)
        .def_readonly("batch_size", &Result::batch_size);

    py::class_<lit::Client>(m, "Client")
        .def(py::init([](const std::string& model, const std::string& vendor, int domain, double timeout_s,
                         const std::string& fastdds_profiles, const std::string& cyclone_config) {
                 return std::make_unique<lit::Client>(options(model, vendor, domain, timeout_s, fastdds_profiles, cyclone_config));
             }),
             py::arg("model") = "", py::arg("vendor") = lit::wire::to_string(lit::wire::default_vendor()), py::arg("domain") = 0, py::arg("timeout_s") = 2.0,
             py::arg("fastdds_profiles") = "", py::arg("cyclone_config") = "",
             "model '' is the server's default; profiles as lit-server takes them (shipped relative paths work)")
        .def("wait_for_server",
             [](lit::Client& c, double timeout_s, size_t n) {
                 py::gil_scoped_release release;
                 return c.wait_for_server(std::chrono::milliseconds(int64_t(timeout_s * 1000)), n);
             },
             py::arg("timeout_s") = 10.0, py::arg("n_servers") = 1)
        .def("servers", &lit::Client::servers)
        .def("metadata",
             [](const lit::Client& c, const std::string& model) -> py::dict {
                 const auto info = c.model_info(model.empty() ? c.options().model : model);
                 if (!info) throw std::runtime_error("no live server announces model '" + model + "'");
                 py::dict d;
                 d["name"] = info->name(), d["version"] = info->version(), d["cameras"] = info->cameras();
                 d["image_size"] = info->image_size(), d["state_dim"] = info->state_dim();
                 d["action_dim"] = info->action_dim(), d["horizon"] = info->horizon();
                 return d;
             },
             py::arg("model") = "")
        .def("infer",
             [](lit::Client& c, const std::map<std::string, Image>& images, const std::string& instruction,
                const Floats& state, uint64_t seed) {
                 const BorrowedObservation b = observation(images, instruction, state, seed);
                 lit::InferResult r;
                 {
                     py::gil_scoped_release release;
                     r = c.infer(b.obs);
                 }
                 return result(r);
             },
             py::arg("images"), py::arg("instruction"), py::arg("state"), py::arg("seed") = 0,
             "one chunk; raises RuntimeError with the server's status and message when it is not OK")
        .def_property_readonly("id", &lit::Client::id);

    py::class_<lit::ActionBroker>(m, "ActionBroker",
                                  "one action per control tick from the current chunk, the next chunk asked for early")
        .def(py::init([](lit::Client& c, double replan_threshold, bool blend, float new_weight) {
                 return std::make_unique<lit::ActionBroker>(c, lit::BrokerOptions{replan_threshold, blend, new_weight});
             }),
             py::arg("client"), py::arg("replan_threshold") = 0.5, py::arg("blend") = true, py::arg("new_weight") = 0.7f,
             py::keep_alive<1, 2>())
        .def("next",
             [](lit::ActionBroker& b, const std::map<std::string, Image>& images, const std::string& instruction,
                const Floats& state, uint64_t seed, double wait_s) -> py::object {
                 const BorrowedObservation o = observation(images, instruction, state, seed);
                 std::optional<std::vector<float>> a;
                 {
                     py::gil_scoped_release release;
                     a = b.next(o.obs, std::chrono::milliseconds(int64_t(wait_s * 1000)));
                 }
                 if (!a) return py::none();
                 Floats out(py::ssize_t(a->size()));
                 std::copy(a->begin(), a->end(), out.mutable_data());
                 return std::move(out);
             },
             py::arg("images"), py::arg("instruction"), py::arg("state"), py::arg("seed") = 0, py::arg("wait_s") = 1.0,
             "this tick's action (float32 array), or None when none came in time (see last_error)")
        .def_property_readonly("tick", &lit::ActionBroker::tick)
        .def_property_readonly("queued", &lit::ActionBroker::queued)
        .def_property_readonly("last_error", &lit::ActionBroker::last_error);
}
