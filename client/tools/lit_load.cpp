// lit-load: a load generator in the spirit of Triton's perf_analyzer.
//   lit-load --concurrency 1,4,16,32 --duration-s 10          closed loop: N requests always in flight
//   lit-load --rate 50,100 --duration-s 10                    open loop: Poisson arrivals at R requests/s
//   lit-load --robots 64 --rate 256                           ... from 64 clients (each Poisson at R / 64)
//   lit-load --engine ckpt.safetensors --concurrency 1,4,16   the engine alone, batch = concurrency
//   lit-load --openpi ws://host:8000 --concurrency 1,32       openpi's WebSocket protocol, a connection per thread
// Real payloads (image files, instruction, state); each request its own noise seed. Reports p50/p90/p95/p99,
// throughput and counts by status per step, as a table and optionally JSON and CSV. No retries: what the
// server answers is what is counted; no_reply counts requests no reply came for at all (client timeouts).
// Every loop is bounded by --duration-s and --max-requests; each step records its start (unix seconds), so
// repeated steps (--rate 30,30,30) are fixed windows that other samples (memory) can be lined up with.
#include "common.h"

#include "lit/openpi_client.h"
#include "lit/policy.h"  // --engine: the engine alone
#include "lit/threads.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <nlohmann/json.hpp>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <functional>
#include <map>
#include <numeric>
#include <random>
#include <thread>

namespace {

using Clock = std::chrono::steady_clock;
using lit::InferResult;

struct Sample {
    lit::msg::StatusCode status;
    double latency_ms, queue_ms, engine_ms;  // engine_ms: this request's preprocessing + its batch's forward pass
    uint32_t batch_size;
    bool answered;  // false: the client gave up with no reply from any server
    std::string version;  // "model@version" that answered OK (empty otherwise): confirms a hot swap from outside
    std::string server;   // the server id that answered, any status (empty without a reply): replicas, failover
};

struct Step {
    std::string mode;  // closed, open, engine
    double load;       // concurrency or rate
    double seconds = 0;
    std::vector<Sample> samples;
    double start_unix_s = 0;
};

double unix_now() { return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count(); }

double pct(std::vector<double> v, double q) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, size_t(std::ceil(q * double(v.size()))) - 1)];
}

nlohmann::json summarize(const Step& s) {
    std::vector<double> lat, outside;  // outside: latency not spent in the engine (transport, queue, server)
    double queue = 0, engine = 0, batch = 0;
    std::array<uint64_t, lit::wire::n_status_codes> counts{};
    uint64_t no_reply = 0;
    std::map<std::string, uint64_t> versions, servers;
    for (const auto& x : s.samples) {
        ++counts[size_t(x.status)];
        no_reply += !x.answered;
        if (!x.server.empty()) ++servers[x.server];
        if (x.status != lit::msg::OK) continue;
        ++versions[x.version];
        lat.push_back(x.latency_ms);
        outside.push_back(x.latency_ms - x.engine_ms);
        queue += x.queue_ms, engine += x.engine_ms, batch += x.batch_size;
    }
    const double n = double(lat.size());
    // where the slowest 1% spent their time: waiting in the server's queue, in the engine (their batch's
    // preprocessing and forward pass), or elsewhere (transport both ways, the hand-offs inside client and server)
    const double p99 = pct(lat, 0.99);
    double tail_n = 0, tail_queue = 0, tail_engine = 0, tail_other = 0, tail_batch = 0;
    for (const auto& x : s.samples)
        if (x.status == lit::msg::OK && x.latency_ms >= p99) {
            ++tail_n, tail_queue += x.queue_ms, tail_engine += x.engine_ms, tail_batch += x.batch_size;
            tail_other += x.latency_ms - x.queue_ms - x.engine_ms;
        }
    const auto tail_mean = [&](double sum) { return tail_n ? sum / tail_n : 0.0; };
    nlohmann::json j = {{"mode", s.mode},
                        {"load", s.load},
                        {"seconds", s.seconds},
                        {"start_unix_s", s.start_unix_s},
                        {"requests", s.samples.size()},
                        {"throughput_rps", s.seconds > 0 ? n / s.seconds : 0.0},
                        {"p50_ms", pct(lat, 0.50)},
                        {"p90_ms", pct(lat, 0.90)},
                        {"p95_ms", pct(lat, 0.95)},
                        {"p99_ms", p99},
                        {"mean_ms", n ? std::accumulate(lat.begin(), lat.end(), 0.0) / n : 0.0},
                        {"server_queue_ms", n ? queue / n : 0.0},
                        {"engine_ms", n ? engine / n : 0.0},
                        {"outside_engine_p50_ms", pct(outside, 0.50)},
                        {"mean_batch_size", n ? batch / n : 0.0},
                        {"p99_tail", {{"requests", tail_n},
                                      {"queue_ms", tail_mean(tail_queue)},
                                      {"engine_ms", tail_mean(tail_engine)},
                                      {"other_ms", tail_mean(tail_other)},
                                      {"batch_size", tail_mean(tail_batch)}}},
                        {"no_reply", no_reply},
                        {"versions", versions},   // OK replies per model@version
                        {"servers", servers}};    // replies (any status) per server id
    for (int c = 0; c < lit::wire::n_status_codes; ++c)
        j["status"][lit::wire::to_string(lit::msg::StatusCode(c))] = counts[size_t(c)];
    return j;
}

Sample sample_of(const InferResult& r) {
    const auto& t = r.reply.timings();
    return {r.reply.status(), r.latency_ms, t.queue_ms(), t.preprocess_ms() + t.inference_ms(), t.batch_size(),
            !r.reply.server_id().empty(), r.reply.status() == lit::msg::OK ? r.reply.model() + "@" + r.reply.version() : "",
            r.reply.server_id()};
}

// openpi observations carry raw uint8 (H, W, 3) arrays: the image files decoded once, before the clock
// (buffers must start empty: the images borrow its elements, which must not move)
lit::Observation as_raw_rgb(const lit::Observation& obs, std::vector<std::vector<uint8_t>>& buffers) {
    lit::Observation raw = obs;
    raw.images.clear();
    buffers.reserve(obs.images.size());
    for (const auto& img : obs.images) {
        cv::Mat bgr = cv::imdecode(cv::Mat(1, int(img.bytes.size()), CV_8U, const_cast<uint8_t*>(img.bytes.data())),
                                   cv::IMREAD_COLOR), rgb;
        if (bgr.empty()) throw lit::Error("camera '" + img.camera + "': cannot decode its image file");
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        buffers.emplace_back(rgb.data, rgb.data + rgb.total() * 3);
        raw.images.push_back({img.camera, lit::ImageEncoding::raw_rgb8, rgb.cols, rgb.rows, buffers.back()});
    }
    return raw;
}

// how one closed-loop thread asks: the shared DDS client, or its own openpi connection (as each openpi robot has)
using Ask = std::function<InferResult(const lit::Observation&)>;

// closed loop: `concurrency` threads, each sending its next request when the last one is answered.
Step closed_loop(const std::function<Ask()>& asker, const lit::Observation& obs, int concurrency, double seconds,
                 size_t max_requests) {
    Step step{"closed", double(concurrency), 0, {}, unix_now()};
    std::mutex mutex;
    std::atomic<size_t> sent{0};
    std::atomic<uint64_t> seed{obs.seed};
    const auto start = Clock::now();
    const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
    std::vector<std::thread> threads;
    for (int t = 0; t < concurrency; ++t)
        threads.emplace_back([&, ask = asker()] {
            lit::Observation o = obs;
            while (Clock::now() < end && sent++ < max_requests) {
                o.seed = seed++;
                const Sample s = sample_of(ask(o));
                std::lock_guard lock(mutex);
                step.samples.push_back(s);
            }
        });
    for (auto& t : threads) t.join();
    step.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return step;
}

// open loop: Poisson arrivals at `rate` per second, whatever the replies do (at most 1024 in flight). Each
// arrival goes to one of the robots drawn uniformly, so every robot is its own Poisson stream at rate / robots.
Step open_loop(const std::vector<std::unique_ptr<lit::Client>>& robots, const lit::Observation& obs, double rate,
               double seconds, size_t max_requests) {
    Step step{"open", rate, 0, {}, unix_now()};
    std::mt19937_64 rng(obs.seed);
    std::exponential_distribution<double> gap(rate);
    std::uniform_int_distribution<size_t> robot(0, robots.size() - 1);
    std::deque<std::future<InferResult>> in_flight;
    lit::Observation o = obs;
    const auto start = Clock::now();
    const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
    auto next = start;
    auto collect = [&](bool all) {
        while (!in_flight.empty() &&
               (all || in_flight.front().wait_for(std::chrono::seconds(0)) == std::future_status::ready)) {
            step.samples.push_back(sample_of(in_flight.front().get()));
            in_flight.pop_front();
        }
    };
    for (size_t i = 0; i < max_requests; ++i) {
        next += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(gap(rng)));
        if (next >= end) break;
        std::this_thread::sleep_until(next);
        collect(false);
        if (in_flight.size() >= 1024) collect(true);
        ++o.seed;
        in_flight.push_back(robots[robot(rng)]->infer_async(o));
    }
    collect(true);
    step.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return step;
}

// the engine alone: batches of `batch` observations back to back, each request counted once.
Step engine_loop(const lit::Policy& policy, lit::EngineThreads& threads, const lit::Observation& obs, int batch,
                 double seconds, size_t max_requests) {
    Step step{"engine", double(batch), 0, {}, unix_now()};
    std::vector<lit::Observation> b(size_t(batch), obs);
    const auto start = Clock::now();
    const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
    while (Clock::now() < end && step.samples.size() < max_requests) {
        for (auto& o : b) ++o.seed;
        threads.apply();
        const auto t0 = Clock::now();
        const auto results = policy.infer(b);
        const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        for (const auto& r : results)
            step.samples.push_back({r.ok() ? lit::msg::OK : lit::msg::INTERNAL, ms, 0, ms, uint32_t(batch), true, "engine", ""});
    }
    step.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return step;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"lit-load: load generator for lit-server"};
    lit::tools::DdsFlags dds;
    dds.add(app);
    std::vector<std::string> images = {"agentview=examples/obs/agentview.png", "wrist=examples/obs/wrist.png"};
    std::string instruction = "pick up the red cube and place it on the plate", state = "0,0,0,0,0,0,0,0";
    std::string model, engine, openpi, json_out, csv_out, label, threads = "auto";
    std::vector<int> concurrency;
    std::vector<double> rates;
    double duration = 10, warmup = 1;
    size_t max_requests = 1000000;
    int timeout_ms = 5000, wait_ms = 15000;
    app.add_option("--image", images, "camera=path.png|jpg, once per camera")->capture_default_str();
    app.add_option("--instruction", instruction)->capture_default_str();
    app.add_option("--state", state)->capture_default_str();
    app.add_option("--model", model, "model name; empty: the server's default");
    app.add_option("--concurrency", concurrency, "closed-loop sweep, e.g. 1,4,16,32")->delimiter(',');
    app.add_option("--rate", rates, "open-loop Poisson rates in requests/s, e.g. 20,50")->delimiter(',');
    app.add_option("--openpi", openpi,
                   "ask over openpi's WebSocket protocol instead, ws://host:port[/model]: one connection per closed-loop "
                   "thread (API key from $LIT_API_KEY)");
    app.add_option("--engine", engine, "run this checkpoint in-process instead (batch size = concurrency)");
    app.add_option("--threads", threads, "--engine only: engine threads, auto (the cores others leave free) or a count")
        ->capture_default_str();
    app.add_option("--duration-s", duration, "per step")->capture_default_str();
    app.add_option("--warmup-s", warmup, "unmeasured load before each step")->capture_default_str();
    app.add_option("--max-requests", max_requests, "per step, a bound on top of the duration")->capture_default_str();
    app.add_option("--timeout-ms", timeout_ms, "per request")->capture_default_str();
    app.add_option("--wait-ms", wait_ms, "how long to wait for a server")->capture_default_str();
    app.add_option("--label", label, "a name for this run in the JSON/CSV output");
    app.add_option("--json", json_out, "write the results as JSON");
    app.add_option("--csv", csv_out, "write the results as CSV");
    bool raw_images = false;
    int robots = 1;
    bool participant_per_robot = false;
    app.add_option("--robots", robots, "DDS: clients the load comes from, each with its own writer and readers")
        ->check(CLI::Range(1, 4096))->capture_default_str();
    app.add_flag("--participant-per-robot", participant_per_robot,
                 "DDS: each robot its own participant (as on its own host) instead of one shared");
    app.add_flag("--raw", raw_images, "DDS: send the images decoded, as raw RGB8, instead of the files' PNG/JPEG bytes");
    LIT_CLI_PARSE(app, argc, argv);
    if (concurrency.empty() && rates.empty()) concurrency = {1, 4, 16, 32};

    try {
        std::vector<std::vector<uint8_t>> buffers;
        const lit::Observation obs = lit::tools::observation_from_files(images, instruction, state, 1, buffers);
        std::vector<Step> steps;
        if (!engine.empty()) {
            const auto policy = lit::Policy::load(engine);
            lit::EngineThreads engine_threads(lit::parse_threads(threads, "--threads"));
            std::printf("%s\n", engine_threads.describe().c_str());
            for (int b : concurrency) {
                engine_loop(*policy, engine_threads, obs, b, warmup, max_requests);
                steps.push_back(engine_loop(*policy, engine_threads, obs, b, duration, max_requests));
            }
        } else if (!openpi.empty()) {
            if (!rates.empty()) throw lit::Error("--openpi: closed loop only (--concurrency); openpi clients wait for each reply");
            const char* key = std::getenv("LIT_API_KEY");
            const lit::OpenpiClientOptions options{.uri = openpi, .api_key = key ? key : "", .keys = {}, .send_seed = true,
                                                   .timeout = std::chrono::milliseconds(timeout_ms),
                                                   .wait = std::chrono::milliseconds(wait_ms)};
            lit::OpenpiClient(options).model();  // waits up to --wait-ms for the server, as over DDS
            std::vector<std::vector<uint8_t>> raw_buffers;
            const lit::Observation raw = as_raw_rgb(obs, raw_buffers);
            const auto asker = [&]() -> Ask {
                auto c = std::make_shared<lit::OpenpiClient>(options);  // connected (and its metadata read) before the clock
                return [c](const lit::Observation& o) { return c->infer(o); };
            };
            for (int c : concurrency) {
                closed_loop(asker, raw, c, warmup, max_requests);
                steps.push_back(closed_loop(asker, raw, c, duration, max_requests));
            }
        } else {
            lit::ClientOptions options;
            options.dds = dds.get();
            options.model = model;
            options.timeout = std::chrono::milliseconds(timeout_ms);
            options.max_attempts = 1;  // no retries: count what the server answers
            // the robots: a client each, with its own writer and readers, on one shared participant or (as robots on
            // their own hosts would be) a participant each
            std::vector<std::unique_ptr<lit::Client>> clients;
            if (!participant_per_robot) options.participant = lit::wire::Participant::create(options.dds);
            for (int r = 0; r < robots; ++r) clients.push_back(std::make_unique<lit::Client>(options));
            for (const auto& client : clients)
                if (!client->wait_for_server(std::chrono::milliseconds(wait_ms))) {
                    std::fprintf(stderr, "lit-load: no server on %s domain %d\n", dds.vendor.c_str(), dds.options.domain);
                    return 3;
                }
            std::vector<std::vector<uint8_t>> raw_buffers;
            const lit::Observation sent = raw_images ? as_raw_rgb(obs, raw_buffers) : obs;
            if (auto problem = clients[0]->check(sent); !problem.empty()) {
                std::fprintf(stderr, "lit-load: the observation does not fit the model: %s\n", problem.c_str());
                return 2;
            }
            // closed-loop thread t asks through robot t mod robots
            std::atomic<size_t> next_robot{0};
            const auto asker = [&]() -> Ask {
                lit::Client* client = clients[next_robot++ % clients.size()].get();
                return [client](const lit::Observation& o) { return client->infer(o); };
            };
            for (int c : concurrency) {
                closed_loop(asker, sent, c, warmup, max_requests);
                steps.push_back(closed_loop(asker, sent, c, duration, max_requests));
            }
            for (double r : rates) {
                open_loop(clients, sent, r, warmup, max_requests);
                steps.push_back(open_loop(clients, sent, r, duration, max_requests));
            }
        }
        nlohmann::json all = nlohmann::json::array();
        std::printf("%-7s %7s %9s %9s %9s %9s %9s %10s %7s %s\n", "mode", "load", "requests", "p50 ms", "p90 ms",
                    "p95 ms", "p99 ms", "req/s", "batch", "status");
        for (const auto& s : steps) {
            auto j = summarize(s);
            if (!label.empty()) j["label"] = label;
            if (s.mode != "engine") j["robots"] = robots, j["participant_per_robot"] = participant_per_robot;
            std::string status;
            for (const auto& [k, v] : j["status"].items())
                if (v.get<uint64_t>() > 0) status += k + "=" + std::to_string(v.get<uint64_t>()) + " ";
            std::printf("%-7s %7g %9zu %9.2f %9.2f %9.2f %9.2f %10.1f %7.2f %s\n", s.mode.c_str(), s.load,
                        s.samples.size(), j["p50_ms"].get<double>(), j["p90_ms"].get<double>(),
                        j["p95_ms"].get<double>(), j["p99_ms"].get<double>(), j["throughput_rps"].get<double>(),
                        j["mean_batch_size"].get<double>(), status.c_str());
            if (s.mode != "engine") {  // in process there is no server to name
                std::string versions, servers;
                for (const auto& [k, v] : j["versions"].items()) versions += " " + k + "=" + std::to_string(v.get<uint64_t>());
                for (const auto& [k, v] : j["servers"].items()) servers += " " + k + "=" + std::to_string(v.get<uint64_t>());
                std::printf("        answered by:%s\n", versions.empty() ? " (none)" : versions.c_str());
                std::printf("        servers:%s\n", servers.empty() ? " (none)" : servers.c_str());
            }
            all.push_back(j);
        }
        if (!json_out.empty()) std::ofstream(json_out) << all.dump(2) << "\n";
        if (!csv_out.empty()) {
            std::ofstream csv(csv_out);
            csv << "label,mode,load,requests,throughput_rps,p50_ms,p90_ms,p95_ms,p99_ms,mean_batch_size";
            for (int c = 0; c < lit::wire::n_status_codes; ++c) csv << "," << lit::wire::to_string(lit::msg::StatusCode(c));
            csv << ",no_reply\n";
            for (const auto& j : all) {
                csv << label << "," << j["mode"].get<std::string>() << "," << j["load"] << "," << j["requests"] << ","
                    << j["throughput_rps"] << "," << j["p50_ms"] << "," << j["p90_ms"] << "," << j["p95_ms"] << ","
                    << j["p99_ms"] << "," << j["mean_batch_size"];
                for (int c = 0; c < lit::wire::n_status_codes; ++c)
                    csv << "," << j["status"][lit::wire::to_string(lit::msg::StatusCode(c))];
                csv << "," << j["no_reply"] << "\n";
            }
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "lit-load: %s\n", e.what());
        return 1;
    }
    return 0;
}
