// fuzz_request: what an attacker on the policy request topic controls, driven through exactly what
// lit-server does on arrival: deserialization of the sample (Fast DDS TopicDataType, as the server's reader
// registers it), the handshake-ping and addressing checks, wire::check_request against the model's published
// metadata, the conversion to an Observation (server/request.h) and one batched forward pass of a tiny
// random-init policy, next to known-good requests. Invariants (any violation aborts):
//   - nothing but a refusal: deserialize() returns false or a sample; the engine answers ok or
//     invalid_argument (never internal) for an admitted request; no sanitizer report;
//   - a bad request cannot harm the others: every request answered ok in the batch gets the same chunk
//     as when it runs alone, and the known-good ones always succeed.
// Input: [mode][rest]. mode even: rest is the serialized payload (encapsulation header + CDR) of one
// Request as a DDS reader gets it. mode odd: rest drives FuzzedDataProvider, which builds 1 to 4 requests
// field by field (cameras, encodings, sizes, image bytes, state, instruction) so that most get past the
// CDR layer and reach the validation and the engine.
// LIT_FUZZ_WRITE_SEEDS=<dir> writes a seed corpus there and exits (scripts/fuzz.sh).
#include "fastdds_types.h"
#include "lit/policy.h"
#include "lit/wire.h"
#include "request.h"

#include <fastdds/dds/topic/TopicDataType.hpp>
#include <fuzzer/FuzzedDataProvider.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

namespace {

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::SerializedPayload_t;

const char* const server_id = "fuzz-server";
const std::vector<std::string> vocabulary = {"<unk>", "pick", "up", "the", "red", "cube", "place", "in", "bowl"};

[[noreturn]] void fail(const char* what, const std::string& detail) {
    std::fprintf(stderr, "fuzz_request: %s: %s\n", what, detail.c_str());
    std::abort();
}

struct Harness {
    std::shared_ptr<const lit::Policy> policy;
    lit::msg::ModelInfo info;
    // the type fastdds_transport.cpp registers for the request topic (its reader calls deserialize()).
    // The IDL enums are generated with a fixed underlying uint32_t, so any 32-bit encoding read from the
    // wire is a valid value: check_request refuses those past PNG.
    std::unique_ptr<dds::TopicDataType> type{lit::wire::make_fastdds_type(lit::wire::Topic::policy_request)};
    std::vector<lit::msg::Request> good;  // always valid, different seeds and instructions
    std::vector<lit::ActionChunk> good_alone;  // their chunks, each run alone

    Harness() {
        lit::ModelConfig c;
        c.d_model = 16, c.n_layers = 1, c.n_heads = 2, c.mlp_ratio = 2;
        c.image_size = 16, c.patch_size = 8, c.max_lang_tokens = 8;
        c.n_latents = 4, c.horizon = 2, c.flow_steps = 2, c.n_goal_tokens = 2;
        c.pose_decoder = lit::PoseDecoder::latent;
        const std::string path = "/tmp/fuzz_request_" + std::to_string(::getpid()) + ".safetensors";
        lit::write_random_checkpoint(path, c, vocabulary, 7);
        policy = lit::Policy::load(path);
        std::remove(path.c_str());
        info = lit::server::model_info("tiny", "v0", lit::server::shape_of(policy->config()));
        for (int k = 0; k < 2; ++k) {
            lit::msg::Request r;
            r.client_id("good");
            r.request_id(uint64_t(k));
            for (const auto& cam : policy->config().cameras) {
                lit::msg::Image img;
                img.camera(cam);
                img.encoding(lit::msg::RAW_RGB8);
                img.width(16), img.height(16);
                std::vector<uint8_t> px(16 * 16 * 3);
                for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t(i * (k + 3) + cam.size());
                img.data(std::move(px));
                r.images().push_back(std::move(img));
            }
            r.state(std::vector<float>(size_t(c.state_dim), 0.1f * float(k + 1)));
            r.instruction(k ? "place the cube in the bowl" : "pick up the red cube");
            r.seed(100 + k);
            good.push_back(std::move(r));
            good_alone.push_back(policy->infer(lit::server::observation_of(good.back())));
            if (!good_alone.back().ok()) fail("a good request fails alone", good_alone.back().error);
        }
    }

    // the payload a DDS reader would get for a request (used for the seed corpus).
    std::vector<uint8_t> serialize(const lit::msg::Request& r) {
        lit::msg::Request copy = r;
        SerializedPayload_t payload(type->getSerializedSizeProvider(&copy)());
        if (!type->serialize(&copy, &payload)) std::abort();
        return {payload.data, payload.data + payload.length};
    }
};

Harness& harness() {
    static Harness h;
    return h;
}

bool same_value(float a, float b) {
    if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
    if (std::isinf(a) || std::isinf(b)) return a == b;
    return std::fabs(a - b) <= 1e-4f * std::max(1.0f, std::max(std::fabs(a), std::fabs(b)));
}
bool same_values(const std::vector<float>& a, const std::vector<float>& b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); ++i)
        if (!same_value(a[i], b[i])) return false;
    return true;
}

// what Server::on_request decides before queueing: false for a ping, another replica's request or a refusal.
// (The deadline check is left out: it depends on the clock, and only compares two integers.)
bool admitted(const Harness& h, const lit::msg::Request& r) {
    if (lit::server::addressed_elsewhere(r, server_id) || lit::server::is_ping(r)) return false;
    if (!r.model().empty() && r.model() != h.info.name()) return false;                     // UNKNOWN_MODEL
    return lit::wire::check_request(h.info, r).empty();
}

// requests built field by field; each field is mostly valid so that later checks get exercised.
lit::msg::Request structured_request(FuzzedDataProvider& in, const Harness& h) {
    const auto& cams = h.policy->config().cameras;
    lit::msg::Request r;
    r.client_id(in.ConsumeBool() ? "fuzz" : in.ConsumeRandomLengthString(16));
    r.request_id(in.ConsumeIntegral<uint64_t>());
    if (in.ConsumeProbability<float>() < 0.05f) r.server_id(in.ConsumeBool() ? server_id : "other");
    if (in.ConsumeProbability<float>() < 0.05f) r.model(in.ConsumeBool() ? "tiny" : "nope");
    const int n_images = in.ConsumeIntegralInRange<int>(0, 3);
    for (int i = 0; i < n_images; ++i) {
        lit::msg::Image img;
        const int cam = in.ConsumeIntegralInRange<int>(0, int(cams.size()));
        img.camera(cam < int(cams.size()) ? cams[size_t(cam)] : in.ConsumeRandomLengthString(12));
        img.encoding(in.ConsumeProbability<float>() < 0.05f ? lit::msg::Encoding(in.ConsumeIntegral<uint32_t>())
                                                            : lit::msg::Encoding(in.ConsumeIntegralInRange<int>(0, 2)));
        const bool nominal = in.ConsumeBool();
        img.width(nominal ? 16 : in.ConsumeIntegralInRange<uint32_t>(0, 70));
        img.height(nominal ? 16 : in.ConsumeIntegralInRange<uint32_t>(0, 70));
        if (img.encoding() == lit::msg::RAW_RGB8 && in.ConsumeBool()) {
            std::vector<uint8_t> px(size_t(img.width()) * img.height() * 3);
            const auto bytes = in.ConsumeBytes<uint8_t>(px.size());
            std::copy(bytes.begin(), bytes.end(), px.begin());
            img.data(std::move(px));
        } else {
            img.data(in.ConsumeBytes<uint8_t>(in.ConsumeIntegralInRange<int>(0, 4096)));
        }
        r.images().push_back(std::move(img));
    }
    const size_t state_dim = h.info.state_dim();
    const size_t n_state = in.ConsumeBool() ? state_dim : in.ConsumeIntegralInRange<size_t>(0, 2 * state_dim);
    for (size_t i = 0; i < n_state; ++i)
        r.state().push_back(in.ConsumeBool() ? in.ConsumeFloatingPointInRange<float>(-3, 3) : in.ConsumeFloatingPoint<float>());
    static const char* const words[] = {"pick", "up", "the", "red", "cube", "place", "in", "bowl", "zzz", "!"};
    if (in.ConsumeBool()) {
        std::string s;
        for (int w = in.ConsumeIntegralInRange<int>(0, 12); w > 0; --w) s += std::string(words[in.ConsumeIntegralInRange<int>(0, 9)]) + " ";
        r.instruction(s);
    } else {
        r.instruction(in.ConsumeRandomLengthString(64));
    }
    r.seed(in.ConsumeIntegral<uint64_t>());
    return r;
}

void write_seeds(const std::string& dir) {
    Harness& h = harness();
    int n = 0;
    auto write = [&](const std::vector<uint8_t>& bytes) {
        std::ofstream(dir + "/seed" + std::to_string(n++), std::ios::binary)
            .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    };
    auto cdr = [&](const lit::msg::Request& r) {
        std::vector<uint8_t> b{0};
        const auto p = h.serialize(r);
        b.insert(b.end(), p.begin(), p.end());
        write(b);
    };
    for (const auto& g : h.good) cdr(g);
    lit::msg::Request r = h.good[0];
    r.images()[0].encoding(lit::msg::PNG);  // a PNG camera (bytes are not a PNG: refused by the decoder)
    cdr(r);
    r = h.good[1];
    r.state().pop_back();  // refused by check_request
    cdr(r);
    cdr(lit::msg::Request{});  // a handshake ping
    // structured mode: a few byte patterns
    for (uint8_t fill : {0x00, 0x01, 0x55, 0xff}) {
        std::vector<uint8_t> b(600, fill);
        b[0] = 1;
        write(b);
    }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    ::setenv("OMP_NUM_THREADS", "1", 0);  // one engine thread: more executions on a small machine
    if (const char* dir = std::getenv("LIT_FUZZ_WRITE_SEEDS")) {
        write_seeds(dir);
        std::exit(0);
    }
    harness();
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size < 1) return 0;
    Harness& h = harness();
    std::vector<lit::msg::Request> requests;
    if (data[0] % 2 == 0) {
        if (size < 2) return 0;
        // untrusted bytes through the reader's TopicDataType, as Fast DDS hands them over
        SerializedPayload_t payload(uint32_t(size - 1));
        std::memcpy(payload.data, data + 1, size - 1);
        payload.length = uint32_t(size - 1);
        lit::msg::Request r;
        if (!h.type->deserialize(&payload, &r)) return 0;  // dropped by the reader
        requests.push_back(std::move(r));
    } else {
        FuzzedDataProvider in(data + 1, size - 1);
        for (int n = in.ConsumeIntegralInRange<int>(1, 4); n > 0; --n) requests.push_back(structured_request(in, h));
    }

    // the server's batch: the admitted requests, interleaved with the good ones
    std::vector<const lit::msg::Request*> batch{&h.good[0]};
    for (const auto& r : requests) {
        if (admitted(h, r)) batch.push_back(&r);
        else if (!r.images().empty() || !r.state().empty()) h.policy->check(lit::server::observation_of(r));  // must not crash
    }
    batch.push_back(&h.good[1]);
    std::vector<lit::Observation> obs;
    for (const auto* r : batch) obs.push_back(lit::server::observation_of(*r));
    const auto results = h.policy->infer(obs);
    if (results.size() != obs.size()) fail("result count", std::to_string(results.size()));
    for (size_t i = 0; i < obs.size(); ++i) {
        const auto& res = results[i];
        if (res.status == lit::Status::internal) fail("internal error for an admitted request", res.error);
        const bool good = i == 0 || i + 1 == obs.size();
        if (good && !res.ok()) fail("a good request failed next to a bad one", res.error);
        const auto alone = good ? h.good_alone[i == 0 ? 0 : 1] : h.policy->infer(obs[i]);
        if (alone.status != res.status) fail("status differs alone and in the batch", res.error + " / " + alone.error);
        if (res.ok() && (alone.horizon != res.horizon || alone.action_dim != res.action_dim ||
                         !same_values(alone.actions, res.actions) || !same_values(alone.goal_pose, res.goal_pose)))
            fail("chunk differs alone and in the batch", "request " + std::to_string(i));
    }
    return 0;
}
