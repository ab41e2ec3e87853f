// test_c_client: examples/c_client/robot.c, a robot written in C from the wire contract alone (Cyclone DDS's C
// API and its own idlc types, no lit-serve code), against lit-server on either vendor. Its chunks must equal the
// engine's for the observation it sends, rebuilt here from the pattern robot.c documents.
#include "../tool_run.h"
#include "loopback.h"

#include <nlohmann/json.hpp>

#include <sstream>

namespace {

using namespace lit;
using namespace lit::test;

// robot.c's robot_pattern: camera cam, row y, column x, channel c
uint8_t robot_pattern(uint32_t cam, uint32_t y, uint32_t x, uint32_t c) { return uint8_t((cam * 97u + y * 7u + x * 3u + c * 41u) & 0xffu); }

// what robot.c's request i carries
Obs robot_observation(const ModelConfig& cfg, int i, const std::string& instruction) {
    Obs o;
    const uint32_t side = uint32_t(cfg.image_size);
    for (uint32_t cam = 0; cam < cfg.cameras.size(); ++cam) {
        std::vector<uint8_t> px(size_t(side) * side * 3);
        for (uint32_t y = 0; y < side; ++y)
            for (uint32_t x = 0; x < side; ++x)
                for (uint32_t c = 0; c < 3; ++c) px[(y * side + x) * 3 + c] = robot_pattern(cam, y, x, c);
        o.bytes.push_back(std::move(px));
    }
    for (size_t cam = 0; cam < cfg.cameras.size(); ++cam)
        o.obs.images.push_back({cfg.cameras[cam], ImageEncoding::raw_rgb8, int(side), int(side), o.bytes[cam]});
    for (int j = 0; j < cfg.state_dim; ++j) o.obs.state.push_back(0.05f * float(j) - 0.1f * float(i));
    o.obs.instruction = instruction;
    o.obs.seed = 1000 + uint64_t(i);
    return o;
}

class CClient : public ::testing::TestWithParam<Vendor> {};

TEST_P(CClient, GetsTheEnginesChunksFromEitherVendorsServer) {
    const int domain = GetParam() == Vendor::fastdds ? 138 : 139;
    Repo repo;
    ServerProcess server(server_args(GetParam(), domain, repo));
    const std::string instruction = "pick up the red cube";
    const ToolRun r = run_tool("CYCLONEDDS_URI=file://" LIT_SOURCE_DIR "/configs/qos/cyclone_loopback.xml " LIT_C_ROBOT_BIN
                               " --domain " + std::to_string(domain) + " --requests 3 --instruction '" + instruction + "'");
    ASSERT_EQ(r.status, 0) << r.out;
    std::istringstream lines(r.out);
    int replies = 0;
    for (std::string line; std::getline(lines, line);) {
        if (line.empty() || line[0] != '{') continue;  // its progress lines on stderr
        const auto j = nlohmann::json::parse(line);
        const int i = j.at("request");
        ASSERT_EQ(i, replies) << line;
        EXPECT_EQ(j.at("status"), int(msg::OK)) << line;
        EXPECT_EQ(j.at("version"), repo.version);
        const Obs o = robot_observation(repo.policy->config(), i, instruction);
        const ActionChunk want = repo.policy->infer(o.obs);
        ASSERT_TRUE(want.ok()) << want.error;
        EXPECT_EQ(j.at("horizon"), want.horizon);
        EXPECT_EQ(j.at("action_dim"), want.action_dim);
        const std::vector<float> got = j.at("actions");
        ASSERT_EQ(got.size(), want.actions.size());
        for (size_t k = 0; k < got.size(); ++k) EXPECT_NEAR(got[k], want.actions[k], 1e-4f) << "request " << i << " action " << k;
        ++replies;
    }
    EXPECT_EQ(replies, 3) << r.out;
    EXPECT_EQ(server.stop(SIGTERM), 0);
}

INSTANTIATE_TEST_SUITE_P(Vendors, CClient, ::testing::Values(Vendor::fastdds, Vendor::cyclone),
                         [](const auto& info) { return vendor_name(info.param); });

}  // namespace
