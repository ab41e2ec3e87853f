// robot: a tiny robot loop on lit-serve's installed client library. It waits for a lit-server, then asks for
// --steps action chunks at 10 Hz, each from a new (synthetic) camera frame and the state its last chunk led to,
// and prints each chunk's first action and latency. Exit 0 when every request was answered OK.
//   robot [--domain N] [--vendor fastdds|cyclone] [--steps N] [--size S] [--fastdds-profiles X] [--cyclone-config Y]
// (profiles as lit-server takes them: a shipped relative path such as configs/qos/fastdds_loopback.xml is found
// in the installed share folder or $LIT_SHARE_DIR)
#include "lit/client.h"

#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

int main(int argc, char** argv) {
    int domain = 0, steps = 10, size = 64;
    std::string vendor = lit::wire::to_string(lit::wire::default_vendor()), fastdds_profiles, cyclone_config;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string flag = argv[i], value = argv[i + 1];
        if (flag == "--domain") domain = std::stoi(value);
        else if (flag == "--vendor") vendor = value;
        else if (flag == "--steps") steps = std::stoi(value);
        else if (flag == "--size") size = std::stoi(value);
        else if (flag == "--fastdds-profiles") fastdds_profiles = value;
        else if (flag == "--cyclone-config") cyclone_config = value;
        else return std::fprintf(stderr, "robot: unknown flag %s\n", flag.c_str()), 2;
    }
    lit::ClientOptions options;
    options.dds.vendor = lit::wire::parse_vendor(vendor);
    options.dds.domain = domain;
    options.dds.fastdds_profiles = fastdds_profiles;
    options.dds.cyclone_config = cyclone_config;
    lit::Client client(options);
    if (!client.wait_for_server(std::chrono::seconds(20))) return std::fprintf(stderr, "robot: no lit-server\n"), 1;

    std::vector<float> state = {-0.15f, 0.0f, 0.25f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
    std::vector<uint8_t> agentview(size_t(size) * size * 3), wrist(agentview.size());
    int ok = 0;
    for (int t = 0; t < steps; ++t) {
        for (size_t i = 0; i < agentview.size(); ++i) agentview[i] = uint8_t(i * 7 + t), wrist[i] = uint8_t(i * 3 - t);
        lit::Observation obs;
        obs.images = {{"agentview", lit::ImageEncoding::raw_rgb8, size, size, agentview},
                      {"wrist", lit::ImageEncoding::raw_rgb8, size, size, wrist}};
        obs.instruction = "put the red cube on the plate";
        obs.state = state;
        obs.seed = uint64_t(t);
        const lit::InferResult r = client.infer(obs);
        if (!r.ok()) {
            std::fprintf(stderr, "robot: step %d: %s\n", t, r.reply.message().c_str());
            continue;
        }
        ++ok;
        const auto& a = r.reply.actions();  // (horizon, action_dim) row-major
        std::printf("step %d: %u x %u chunk in %.1f ms, first action", t, r.reply.horizon(), r.reply.action_dim(), r.latency_ms);
        for (uint32_t k = 0; k < r.reply.action_dim(); ++k) std::printf(" %+.3f", a[k]);
        std::printf("\n");
        for (int k = 0; k < 3; ++k) state[size_t(k)] += 0.01f * a[size_t(k)];  // the arm moved a little
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    std::printf("%d of %d requests answered OK\n", ok, steps);
    return ok == steps ? 0 : 1;
}
