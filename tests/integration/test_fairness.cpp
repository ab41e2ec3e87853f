// test_fairness: one client cannot stall the others. A robot's latency alone and while another client floods
// lit-server with slow-to-decode and oversized requests (server/prepare_pool.h). Runs alone (RUN_SERIAL): its
// phases compare waiting times, and other tests starting and stopping on the same two cores would change them
// between phases. Domain 166.
#include "loopback.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdlib>

namespace {

using namespace lit::test;
namespace msg = lit::msg;

[[maybe_unused]] const bool omp_one = setenv("OMP_NUM_THREADS", "1", 1) == 0;

// p-th percentile (0..1) of the latencies, nearest rank
double percentile(std::vector<double> ms, double p) {
    std::sort(ms.begin(), ms.end());
    return ms[std::min(ms.size() - 1, size_t(p * double(ms.size())))];
}

// a robot's requests alone (before and after) and while another client floods the server with requests that
// each take many milliseconds to decode (two 1024x1024 PNGs, the largest the limits allow) and with oversized ones
// (refused on arrival): the flood's preparation holds one preparing thread, never a batch, so a robot's request
// never waits for one of the flood's preparations, only for the batch in progress. Asserted on the server's own
// timings: the robot's waiting p99 under the flood is within its waiting p99 alone plus half the flood's median
// preparation plus the p99 of a batch's inference. Both sides stretch with
// whatever else the machine runs (beside stress-ng the flood's median preparation went from 28 to 62-77 ms);
// a ratio of round trips did not (it exceeded 2x in 3 of 8 loaded runs with the pool fair). Seen red with one
// FIFO for every client (the robot waited behind the flood's queue), and with the flood let onto both preparing
// threads (waiting p99 51.8 ms against a bound of 32.6).
TEST(Fairness, AFloodOfSlowToDecodeRequestsDoesNotHoldUpAnotherClient) {
    constexpr int domain = 166, n = 300;
    Repo repo;
    const std::string big = LIT_SOURCE_DIR "/models/default.safetensors";
    const auto engine = lit::Policy::load(big);
    ServerProcess server(server_args(Vendor::fastdds, domain, repo, {"--threads", "1", "--model", "big=" + big}));
    auto co = client_options(Vendor::fastdds, domain, 20000ms);
    co.model = "big";
    lit::Client robot(co);
    ASSERT_TRUE(robot.wait_for_server(20s));
    // the robot's round trip and waiting (to be prepared and for a batch, server/service.cpp) p99; also printed:
    // the rest of the server's part (preparing, inference)
    struct P99 {
        double round_trip, waiting, inference;
    };
    auto robot_p99 = [&](unsigned first_seed) -> P99 {
        std::vector<double> ms, wait, prep, infer;
        for (int i = 0; i < n; ++i) {
            const Obs o = make_obs(first_seed + unsigned(i), 64);
            const auto r = robot.infer(o.obs);
            EXPECT_EQ(r.reply.status(), msg::OK) << r.reply.message();
            if (!r.ok()) return {1e9, 1e9, 1e9};
            if (i % 20 == 0) expect_same_chunk(r.reply, engine->infer(o.obs));
            ms.push_back(r.latency_ms);
            wait.push_back(r.reply.timings().queue_ms());
            prep.push_back(r.reply.timings().preprocess_ms());
            infer.push_back(r.reply.timings().inference_ms());
        }
        std::printf("robot p50/p99 ms: round trip %.2f/%.2f, waiting %.2f/%.2f, preparing %.2f/%.2f, inference %.2f/%.2f\n",
                    percentile(ms, 0.5), percentile(ms, 0.99), percentile(wait, 0.5), percentile(wait, 0.99),
                    percentile(prep, 0.5), percentile(prep, 0.99), percentile(infer, 0.5), percentile(infer, 0.99));
        return {percentile(ms, 0.99), percentile(wait, 0.99), percentile(infer, 0.99)};
    };
    robot_p99(1);  // warm
    const P99 alone_before = robot_p99(1000);

    // the flood: a flat 1024x1024 PNG is a few KB on the wire and 3 MB to inflate
    cv::Mat m(1024, 1024, CV_8UC3, cv::Scalar(40, 90, 160));
    for (int y = 0; y < m.rows; y += 64) m.row(y).setTo(cv::Scalar(200, 20, 20));  // stripes, as a scene has edges
    std::vector<uint8_t> png;
    ASSERT_TRUE(cv::imencode(".png", m, png, {cv::IMWRITE_PNG_COMPRESSION, 9}));
    ASSERT_LT(png.size(), 64u * 1024) << "the flood's cost is its decoding, not its bytes on the wire";
    auto flood_dds = lit::wire::Participant::create(loopback(Vendor::fastdds, domain));
    RawPeer flood(flood_dds, "flood");
    ASSERT_TRUE(flood.matched());
    std::atomic<uint64_t> sent{0};
    ThreadGroup flooding;
    flooding.add([&] {
        for (uint64_t id = 1; !flooding.stop; ++id) {
            msg::Request r;
            r.client_id("flood"), r.request_id(id), r.model("big"), r.seed(id);
            for (const char* cam : {"agentview", "wrist"}) {
                msg::Image img;
                img.camera(cam), img.encoding(msg::PNG), img.data(png);
                r.images().push_back(img);
            }
            r.state(std::vector<float>(8, 0.1f));
            r.instruction(id % 4 == 0 ? std::string(4096, 'a') : "pick up the red cube");  // a quarter oversized
            flood.writer->write(r);
            ++sent;
            std::this_thread::sleep_for(5ms);  // 200 requests/s: far more than one thread decodes
        }
    });
    ASSERT_TRUE(eventually([&] { return flood.wait_count(20, 1s); }, 20s));
    const P99 flooded = robot_p99(5000);
    flooding.join();
    ASSERT_TRUE(flood.wait_count(size_t(sent.load()), 30s)) << "every flood request is answered";
    // alone again, after: the reference is the mean of before and after, so a machine whose other load drifts
    // during the test (a shared CI host) does not decide the ratio
    const P99 alone_after = robot_p99(9000);
    const double alone_waiting = (alone_before.waiting + alone_after.waiting) / 2;
    std::map<msg::StatusCode, int> flood_status;
    std::vector<double> flood_preparing;
    {
        std::lock_guard lock(flood.mutex);
        for (const auto& [id, r] : flood.replies) {
            ++flood_status[r.status()];
            if (r.status() == msg::OK) flood_preparing.push_back(r.timings().preprocess_ms());
        }
    }
    ASSERT_FALSE(flood_preparing.empty()) << "the flood was computed too, only not ahead of the robot";
    const double flood_preparation = percentile(flood_preparing, 0.5);
    std::printf("robot p99 ms alone (before, after): round trip %.2f, %.2f, waiting %.2f, %.2f; under a flood of %llu "
                "requests of %zu bytes of PNG each (%d OK, %d BUSY, %d INVALID_ARGUMENT; median preparation %.2f ms): "
                "round trip %.2f, waiting %.2f\n",
                alone_before.round_trip, alone_after.round_trip, alone_before.waiting, alone_after.waiting,
                (unsigned long long)sent.load(), 2 * png.size(), flood_status[msg::OK], flood_status[msg::BUSY],
                flood_status[msg::INVALID_ARGUMENT], flood_preparation, flooded.round_trip, flooded.waiting);
    EXPECT_GT(flood_status[msg::BUSY], 0);  // and more than its share was refused
    EXPECT_EQ(flood_status[msg::INVALID_ARGUMENT], int(sent.load() / 4));
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    // instrumented builds slow the server's own code and not the (system) PNG decoder: the bound is the Release
    // suite's to assert; here the run checks memory and threads under the flood
    std::printf("sanitizer build: the waiting bound is asserted in the Release suite only\n");
#else
    EXPECT_LE(flooded.waiting, alone_waiting + flood_preparation / 2 + flooded.inference)
        << "alone " << alone_waiting << " ms, inference p99 " << flooded.inference << " ms";
#endif
}

}  // namespace
