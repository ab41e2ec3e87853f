// test_sim_remote: simulated robots as clients of a real lit-server (loopback) run the same episode loop as
// the in-process planner; the same observations and seeds give the same chunks, so the same actions.
#include "eval.h"
#include "integration/loopback.h"
#include "remote.h"
#include "tasks.h"

#include <gtest/gtest.h>


namespace {

using namespace lit::sim;
using namespace std::chrono_literals;

TEST(SimRemote, ServedPolicyDrivesTheSameEpisodesAsInProcess) {
    lit::test::TempDir dir;
    const std::string ckpt = dir.file("tiny.safetensors");
    lit::write_random_checkpoint(ckpt, lit::test::tiny_config(), lit::test::vocab, 3);
    const int domain = 190;
    lit::test::ServerProcess server({"--config", "configs/server.yaml", "--vendor", "cyclone", "--domain",
                                     std::to_string(domain), "--model", "tiny=" + ckpt, "--log-level", "warn"});
    const lit::wire::Options dds = lit::test::loopback(lit::wire::Vendor::cyclone, domain);
    auto participant = lit::wire::Participant::create(dds);
    auto client = [&] {
        lit::ClientOptions o;
        o.dds = dds, o.participant = participant, o.model = "tiny", o.timeout = 5000ms;
        auto c = std::make_unique<lit::Client>(o);
        EXPECT_TRUE(c->wait_for_server(20s));
        return c;
    };

    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 8;
    Episode ep = make_episode(t, 3);
    ep.task = &t;
    Env env(16);
    ClientPlanner remote(client());
    PolicyPlanner local(lit::Policy::load(ckpt));
    std::vector<Action> served, in_process;
    run_episode(env, ep, remote, 2, [&](const Obs&, const Action& a) { served.push_back(a); });
    run_episode(env, ep, local, 2, [&](const Obs&, const Action& a) { in_process.push_back(a); });
    ASSERT_EQ(served.size(), 8u);
    ASSERT_EQ(in_process.size(), 8u);
    for (size_t i = 0; i < served.size(); ++i)
        for (int k = 0; k < 7; ++k) EXPECT_NEAR(served[i][k], in_process[i][k], 1e-4f) << "step " << i << " dim " << k;

    // two robots in parallel, each its own client
    std::vector<Outcome> out = evaluate({{ep}, {ep}}, [&](const Env&) { return std::make_unique<ClientPlanner>(client()); },
                                        4, 2, 16, false);
    ASSERT_EQ(out.size(), 2u);
    for (const auto& o : out) EXPECT_EQ(o.steps, 8);
}

// the same episode over openpi's WebSocket protocol (lit::OpenpiClient against the server's front end)
TEST(SimRemote, OpenpiClientDrivesTheSameEpisodesAsInProcess) {
    lit::test::TempDir dir;
    const std::string ckpt = dir.file("tiny.safetensors");
    lit::write_random_checkpoint(ckpt, lit::test::tiny_config(), lit::test::vocab, 4);
    const int port = lit::test::free_port();
    lit::test::ServerProcess server({"--config", "configs/server.yaml", "--vendor", "cyclone", "--domain", "191",
                                     "--model", "tiny=" + ckpt, "--websocket-port", std::to_string(port),
                                     "--log-level", "warn"});
    lit::OpenpiClientOptions o;
    o.uri = "ws://127.0.0.1:" + std::to_string(port) + "/tiny";
    o.wait = 20000ms;  // the server may still be loading
    auto c = std::make_unique<lit::OpenpiClient>(o);
    EXPECT_EQ(c->model().name(), "tiny");
    EXPECT_EQ(c->model().cameras(), (std::vector<std::string>{"agentview", "wrist"}));

    Task t = find_task("goal_red_cube_plate");
    t.max_steps = 8;
    Episode ep = make_episode(t, 5);
    ep.task = &t;
    Env env(16);
    ClientPlanner remote(std::move(c));
    PolicyPlanner local(lit::Policy::load(ckpt));
    std::vector<Action> served, in_process;
    run_episode(env, ep, remote, 2, [&](const Obs&, const Action& a) { served.push_back(a); });
    run_episode(env, ep, local, 2, [&](const Obs&, const Action& a) { in_process.push_back(a); });
    ASSERT_EQ(served.size(), 8u);
    for (size_t i = 0; i < served.size(); ++i)
        for (int k = 0; k < 7; ++k) EXPECT_NEAR(served[i][k], in_process[i][k], 1e-4f) << "step " << i << " dim " << k;

    // a frame the server refuses comes back as an error reply, not an exception, and the connection goes on
    o.wait = 0ms;
    lit::OpenpiClient bad(o);
    const Obs now = env.observe();  // the observation borrows its image bytes
    lit::Observation short_state = to_observation(now, "put the red cube on the plate", 1);
    short_state.state.resize(3);
    const lit::InferResult r = bad.infer(short_state);
    EXPECT_EQ(r.reply.status(), lit::msg::INVALID_ARGUMENT);
    EXPECT_NE(r.reply.message().find("state"), std::string::npos) << r.reply.message();
    EXPECT_TRUE(bad.infer(to_observation(now, "put the red cube on the plate", 1)).ok());
    o.uri = "ws://127.0.0.1:" + std::to_string(port) + "/none";
    EXPECT_THROW(lit::OpenpiClient{o}, lit::Error);  // no such model: the upgrade is refused (404)
}

}  // namespace
