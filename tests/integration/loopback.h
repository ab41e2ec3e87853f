// loopback.h - what the server integration tests share: loopback-only DDS options, tiny checkpoints,
// observations that own their bytes, and lit-server run as a child process.
#pragma once

#include "lit/client.h"
#include "lit/policy.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace lit::test {

namespace fs = std::filesystem;

inline const std::vector<std::string> vocab = {"<unk>", "pick", "up", "the", "red", "cube", "place", "plate"};

inline ModelConfig tiny_config() {
    ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 2, c.mlp_ratio = 2;
    c.image_size = 16, c.patch_size = 8, c.max_lang_tokens = 8;
    c.horizon = 4, c.n_latents = 8, c.n_goal_tokens = 2, c.flow_steps = 3;
    return c;
}

// the loopback configs of configs/qos (tests run in the source tree).
inline wire::Options loopback(wire::Vendor vendor, int domain) {
    return {.vendor = vendor,
            .domain = domain,
            .fastdds_profiles = "configs/qos/fastdds_loopback.xml",
            .cyclone_config = "configs/qos/cyclone_loopback.xml"};
}

// an observation owning its image bytes (not copyable: the spans point into bytes).
struct Obs {
    std::vector<std::vector<uint8_t>> bytes;
    Observation obs;
    Obs() = default;
    Obs(const Obs&) = delete;
    Obs(Obs&&) = default;
};

inline Obs make_obs(unsigned seed, int side = 16) {
    Obs o;
    std::mt19937 rng(seed);
    for (int c = 0; c < 2; ++c) {
        std::vector<uint8_t> px(size_t(side) * side * 3);
        for (auto& p : px) p = uint8_t(rng());
        o.bytes.push_back(std::move(px));
    }
    o.obs.images = {{"agentview", ImageEncoding::raw_rgb8, side, side, o.bytes[0]},
                    {"wrist", ImageEncoding::raw_rgb8, side, side, o.bytes[1]}};
    o.obs.instruction = seed % 2 ? "pick up the red cube" : "place the cube on the plate";
    o.obs.state = {0.01f * float(seed % 50), -0.2f, 0.3f, 0.0f, 0.5f, -0.1f, 0.04f, -0.04f};
    o.obs.seed = 1000 + seed;
    return o;
}

// the reply carries what the engine gives for the same observation and seed (batched: within 1e-4).
inline void expect_same_chunk(const msg::Reply& r, const ActionChunk& want) {
    ASSERT_EQ(r.status(), msg::OK) << r.message();
    ASSERT_EQ(int(r.horizon()), want.horizon);
    ASSERT_EQ(int(r.action_dim()), want.action_dim);
    ASSERT_EQ(r.actions().size(), want.actions.size());
    for (size_t i = 0; i < want.actions.size(); ++i) ASSERT_NEAR(r.actions()[i], want.actions[i], 1e-4f) << "action " << i;
    ASSERT_EQ(r.goal_pose().size(), want.goal_pose.size());
    for (size_t i = 0; i < want.goal_pose.size(); ++i) ASSERT_NEAR(r.goal_pose()[i], want.goal_pose[i], 1e-4f);
}

// lit-server as a child process; killed (SIGKILL) if still running at the end.
class ServerProcess {
public:
    explicit ServerProcess(std::vector<std::string> args) {
        args.insert(args.begin(), LIT_SERVER_BIN);
        const pid_t parent = getpid();
        pid_ = fork();
        if (pid_ == 0) {
            // dies with the test: a test that aborts (a failed assertion in a sanitizer build) leaves no
            // server behind holding ctest's output pipe open until the timeout
            prctl(PR_SET_PDEATHSIG, SIGKILL);
            if (getppid() != parent) _exit(127);
            std::vector<char*> argv;
            for (auto& a : args) argv.push_back(a.data());
            argv.push_back(nullptr);
            execv(argv[0], argv.data());
            _exit(127);
        }
    }
    ~ServerProcess() {
        if (pid_ > 0) stop(SIGKILL);
    }
    // sends sig and returns the exit status (-1 for a signal death).
    int stop(int sig) {
        kill(pid_, sig);
        int status = 0;
        waitpid(pid_, &status, 0);
        pid_ = -1;
        if (sig == SIGKILL) std::system("fastdds shm clean > /dev/null 2>&1");  // segments of the dead process
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    pid_t pid() const { return pid_; }

private:
    pid_t pid_ = -1;
};

// a fresh folder per test, removed at the end.
class TempDir {
public:
    TempDir() {
        path_ = fs::temp_directory_path() / ("lit_it_" + std::to_string(getpid()) + "_" +
                                             ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~TempDir() { fs::remove_all(path_); }
    std::string file(const std::string& name) const { return (path_ / name).string(); }
    std::string str() const { return path_.string(); }

private:
    fs::path path_;
};

}  // namespace lit::test
