// wire.cpp - vendor choice, topic names and small shared helpers of the transport.
#include "lit/wire.h"

#include "adapters.h"

#include "lit/image.h"
#include "lit/quote.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

namespace lit::wire {

Vendor parse_vendor(const std::string& name) {
    if (name == "fastdds" || name == "fast") return Vendor::fastdds;
    if (name == "cyclone" || name == "cyclonedds") return Vendor::cyclone;
    throw std::invalid_argument("unknown DDS vendor '" + name + "' (expected fastdds or cyclone)");
}

std::string to_string(Vendor v) { return v == Vendor::fastdds ? "fastdds" : "cyclone"; }

bool vendor_built(Vendor v) { return v == Vendor::fastdds ? LIT_WITH_FASTDDS : LIT_WITH_CYCLONE; }

Vendor default_vendor() { return vendor_built(Vendor::fastdds) ? Vendor::fastdds : Vendor::cyclone; }

void flush_vendor_logs() {
#if LIT_WITH_FASTDDS
    flush_fastdds_logs();  // Cyclone writes its log synchronously
#endif
}

const char* topic_name(Topic t) {
    switch (t) {
        case Topic::policy_request: return "rq/lit/policyRequest";
        case Topic::policy_reply: return "rr/lit/policyReply";
        case Topic::control_request: return "rq/lit/controlRequest";
        case Topic::control_reply: return "rr/lit/controlReply";
        case Topic::metadata: return "lit/metadata";
        case Topic::status: return "lit/status";
    }
    return "";
}

TopicQos topic_qos(Topic t) {
    switch (t) {
        case Topic::metadata: return {true, true, 1, 1024};  // keyed by server_id: up to 1024 servers
        case Topic::status: return {false, false, 8};  // published every second; a lost one is replaced soon
        default: return {true, false, 256};            // requests and replies: never lost, many in flight
    }
}

EnclaveFiles enclave_files(const std::string& enclave) {
    // the sros2 file names, so a ROS 2 keystore enclave works too
    const auto uri = [&](const char* name) {
        const auto path = std::filesystem::absolute(std::filesystem::path(enclave) / name);
        if (!std::filesystem::is_regular_file(path))
            throw std::runtime_error("security enclave " + enclave + ": missing " + path.string());
        return "file://" + path.string();  // file:///abs/path: Fast DDS needs the two slashes
    };
    return {uri("identity_ca.cert.pem"),    uri("cert.pem"),       uri("key.pem"),
            uri("permissions_ca.cert.pem"), uri("governance.p7s"), uri("permissions.p7s")};
}

std::string resolve_shipped_path(const std::string& path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (path.empty() || path.front() == '<' || fs::path(path).is_absolute() || fs::exists(path, ec)) return path;
    std::vector<fs::path> roots;
    if (const char* share = std::getenv("LIT_SHARE_DIR"); share && *share) roots.emplace_back(share);
#ifdef LIT_SOURCE_DIR
    roots.emplace_back(LIT_SOURCE_DIR);
#endif
    // an installed tool: <prefix>/bin/tool -> <prefix>/share/lit-serve, whatever the prefix (cmake --install, .debs)
    if (const fs::path exe = fs::read_symlink("/proc/self/exe", ec); !ec)
        roots.push_back(exe.parent_path().parent_path() / "share" / "lit-serve");
    for (const auto& root : roots)
        if (fs::exists(root / path, ec)) return (root / path).string();
    return path;
}

std::shared_ptr<Participant> Participant::create(const Options& options) {
    Options o = options;
    o.fastdds_profiles = resolve_shipped_path(o.fastdds_profiles);
    o.cyclone_config = resolve_shipped_path(o.cyclone_config);
    o.security_enclave = resolve_shipped_path(o.security_enclave);
    if (!vendor_built(o.vendor))
        throw std::runtime_error("this build of lit-serve has no " + to_string(o.vendor) + " adapter (configured with " +
                                 (o.vendor == Vendor::fastdds ? "LIT_WITH_FASTDDS" : "LIT_WITH_CYCLONE") +
                                 "=OFF): use the vendor " + to_string(default_vendor()));
#if LIT_WITH_FASTDDS
    if (o.vendor == Vendor::fastdds) return make_fastdds_participant(o);
#endif
#if LIT_WITH_CYCLONE
    if (o.vendor == Vendor::cyclone) return make_cyclone_participant(o);
#endif
    return nullptr;  // unreachable: vendor_built() refused it
}

const char* to_string(msg::StatusCode s) {
    switch (s) {
        case msg::OK: return "OK";
        case msg::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
        case msg::UNKNOWN_MODEL: return "UNKNOWN_MODEL";
        case msg::BUSY: return "BUSY";
        case msg::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
        case msg::INTERNAL: return "INTERNAL";
    }
    return "?";
}

std::string check_strings(const msg::Request& r, const RequestLimits& limits) {
    const auto too_long = [&](const std::string& what, const std::string& s) {
        return what + " of " + std::to_string(s.size()) + " bytes, over the limit of " +
               std::to_string(limits.max_name_bytes) + " (limits.max_name_bytes)";
    };
    if (r.client_id().size() > limits.max_name_bytes) return too_long("client_id", r.client_id());
    if (r.server_id().size() > limits.max_name_bytes) return too_long("server_id", r.server_id());
    if (r.model().size() > limits.max_name_bytes) return too_long("model name", r.model());
    for (const auto& img : r.images())
        if (img.camera().size() > limits.max_name_bytes) return too_long("camera name", img.camera());
    if (r.instruction().size() > limits.max_instruction_bytes)
        return "the instruction has " + std::to_string(r.instruction().size()) + " bytes, over the limit of " +
               std::to_string(limits.max_instruction_bytes) + " (limits.max_instruction_bytes)";
    return {};
}

std::string check_request(const msg::ModelInfo& model, const msg::Request& r, const RequestLimits& limits) {
    if (auto problem = check_strings(r, limits); !problem.empty()) return problem;
    if (r.images().size() > limits.max_images)
        return std::to_string(r.images().size()) + " images, over the limit of " + std::to_string(limits.max_images) +
               " (limits.max_images)";
    for (const auto& img : r.images()) {
        if (img.data().size() > limits.max_image_bytes)
            return "camera " + quote(img.camera()) + ": " + std::to_string(img.data().size()) +
                   " bytes of image data, over the limit of " + std::to_string(limits.max_image_bytes) +
                   " (limits.max_image_bytes)";
        if (img.encoding() == msg::RAW_RGB8 && (img.width() > limits.max_image_side || img.height() > limits.max_image_side))
            return "camera " + quote(img.camera()) + ": raw image of " + std::to_string(img.width()) + "x" +
                   std::to_string(img.height()) + ", over the limit of " + std::to_string(limits.max_image_side) +
                   " pixels a side (limits.max_image_side)";
        // an encoded image's header says how large it decodes (a 1 MB PNG can hold 20000x20000 pixels);
        // an unreadable header is left to the engine's decoder, which names the problem
        if (img.encoding() != msg::RAW_RGB8)
            if (const auto size = encoded_image_size(img.data());
                size && (uint32_t(size->width) > limits.max_image_side || uint32_t(size->height) > limits.max_image_side))
                return "camera " + quote(img.camera()) + ": " + (img.encoding() == msg::PNG ? "PNG" : "JPEG") + " of " +
                       std::to_string(size->width) + "x" + std::to_string(size->height) + " pixels, over the limit of " +
                       std::to_string(limits.max_image_side) + " pixels a side (limits.max_image_side)";
    }
    if (r.state().size() != model.state_dim())
        return "state has " + std::to_string(r.state().size()) + " values, expected " + std::to_string(model.state_dim());
    for (const auto& img : r.images()) {
        if (std::find(model.cameras().begin(), model.cameras().end(), img.camera()) == model.cameras().end()) {
            std::string cameras;
            for (const auto& c : model.cameras()) cameras += (cameras.empty() ? "" : ", ") + c;
            return "unknown camera " + quote(img.camera()) + " (the model's cameras: " + cameras + ")";
        }
        if (img.data().empty()) return "camera " + quote(img.camera()) + " has no image data";
        if (img.encoding() == msg::RAW_RGB8 && size_t(img.width()) * img.height() * 3 != img.data().size())
            return "camera " + quote(img.camera()) + ": raw RGB8 image of " + std::to_string(img.width()) + "x" +
                   std::to_string(img.height()) + " needs " + std::to_string(size_t(img.width()) * img.height() * 3) +
                   " bytes, got " + std::to_string(img.data().size());
        if (img.encoding() > msg::PNG) return "camera " + quote(img.camera()) + ": unknown encoding";
    }
    for (const auto& cam : model.cameras()) {
        const auto n = std::count_if(r.images().begin(), r.images().end(),
                                     [&](const msg::Image& i) { return i.camera() == cam; });
        if (n == 0) return "camera " + quote(cam) + " is missing";
        if (n > 1) return "camera " + quote(cam) + " is given twice";
    }
    if (r.instruction().empty()) return "the instruction is empty";
    return {};
}

int64_t now_ns() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
}

}  // namespace lit::wire
