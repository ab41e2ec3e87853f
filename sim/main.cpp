// lit-sim: the LIBERO-style tabletop benchmark.
//   lit-sim collect    --suite all --demos 50 --out data/sim        scripted demonstrations, LIBERO-layout HDF5
//                      [--takeover CKPT]                             ... from states a policy reaches
//   lit-sim manifest   --per-level 1 --out configs/sim_perturb.json  perturbation instances (seven dimensions)
//   lit-sim eval-local --checkpoint m.safetensors [--manifest M]     in-process evaluation with lit::Policy
//   lit-sim eval       --manifest M [--vendor cyclone]               the same episodes through lit-server (DDS builds)
//   lit-sim render     --task goal_red_cube_plate --out /tmp/frames  one episode's first frames as PNG and its state (--repeat: timing)
#include "collect.h"
#include "dataset.h"
#include "env.h"
#include "eval.h"
#include "report.h"
#include "expert.h"
#include "seeds.h"
#include "intervene.h"
#include "perturb.h"
#include "pretrain_data.h"
#include "tasks.h"
#ifdef LIT_SIM_REMOTE
#include "remote.h"
#endif

#include "lit/cli.h"
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <csignal>
#include <algorithm>
#include <optional>
#include <thread>

namespace fs = std::filesystem;
using namespace lit::sim;
using nlohmann::json;

namespace {

// demonstrations use layout seeds seed * 1000003 + attempt (collect_demos); evaluation seeds come from the
// manifest or start far above them.
constexpr uint64_t eval_seed_base = 1ull << 40;

extern "C" void on_interrupt(int sig) {
    request_stop();
    std::signal(sig, SIG_DFL);
}

struct CollectArgs {
    std::string suite = "all", task, out = "data/sim";
    int demos = 50, size = 128, jobs = 2;
    uint64_t seed = 0;
    double slip_prob = 0.25;
    std::string takeover;  // a checkpoint that drives each attempt until the expert takes over
    int takeover_exec = 4;
    double takeover_horizon = 0.4;
};

void collect(const CollectArgs& a) {
    std::vector<const Task*> tasks = a.task.empty() ? suite_tasks(a.suite) : std::vector<const Task*>{&find_task(a.task)};
    fs::create_directories(a.out);
    std::atomic<size_t> next{0};
    std::mutex print;
    auto t0 = std::chrono::steady_clock::now();
    std::atomic<long> steps{0};
    std::shared_ptr<const lit::Policy> policy;
    std::string version;
    if (!a.takeover.empty()) policy = lit::Policy::load(a.takeover), version = lit::content_hash(a.takeover);
    auto worker = [&] {
        Env env(a.size);
        std::optional<PolicyPlanner> driver;
        if (policy) driver.emplace(policy, version);
        const Takeover takeover{driver ? &*driver : nullptr, a.takeover_exec, a.takeover_horizon};
        for (size_t i; (i = next++) < tasks.size();) {
            const Task& t = *tasks[i];
            json env_args = {{"env_name", "lit-sim"}, {"type", "mujoco"},
                             {"env_kwargs", {{"camera_heights", a.size}, {"camera_widths", a.size}, {"control_freq", control_hz},
                                             {"camera_names", {"agentview", "robot0_eye_in_hand"}}, {"seed", a.seed}}}};
            if (driver)
                env_args["takeover"] = {{"checkpoint", version}, {"exec", a.takeover_exec},
                                        {"horizon", a.takeover_horizon}};
            DatasetWriter w((fs::path(a.out) / (t.name + "_demo.hdf5")).string(), t, env_args);
            int attempts = collect_demos(env, t, a.demos, a.seed, w, a.slip_prob, driver ? &takeover : nullptr);
            steps += w.steps();
            std::lock_guard lock(print);
            std::printf("%-34s %d demos kept of %d attempts\n", t.name.c_str(), w.demos(), attempts);
            std::fflush(stdout);
        }
    };
    std::vector<std::thread> pool;
    for (int j = 0; j < std::max(1, std::min<int>(a.jobs, int(tasks.size()))); ++j) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%ld steps in %.1f s (%.0f steps/s) with %d workers at %dx%d\n", long(steps), s, steps / s, a.jobs, a.size, a.size);
}

struct EvalArgs {
    std::string checkpoint, manifest, suite = "all", dimension, out = "sim_eval", threads = "auto";
    std::string precision = "fp32", reference_precision;  // eval-local: the engine's, and a second one compared on every chunk
    bool expert = false;
    int episodes = -1, exec = 4, exec_holding = 0, jobs = 2, size = 128, max_instances = 0, videos = 0;
    uint64_t seed = 0;
    std::string seed_registry;  // empty: configs/eval/seeds.json when it is there
    std::vector<int> ids;  // only these episodes of the list (e.g. to record videos of chosen outcomes)
    std::string shard;     // "K/N": only the episodes whose id % N == K (one of N hosts), merged by `lit-sim merge`
};

// "K/N" -> (K, N); ("", 0/1) when empty
std::pair<int, int> parse_shard(const std::string& s) {
    if (s.empty()) return {0, 1};
    int k = -1, n = 0;
    char slash = 0, extra = 0;
    if (std::sscanf(s.c_str(), "%d%c%d%c", &k, &slash, &n, &extra) != 3 || slash != '/' || n < 1 || k < 0 || k >= n)
        throw std::runtime_error("--shard '" + s + "': expected K/N with 0 <= K < N, e.g. 0/2");
    return {k, n};
}

std::vector<Job> make_jobs(const EvalArgs& a) {
    std::vector<Job> jobs;
    int nominal = a.episodes >= 0 ? a.episodes : (a.manifest.empty() ? 10 : 0);
    for (const Task* t : suite_tasks(a.suite))
        for (int k = 0; k < nominal; ++k) jobs.push_back({make_episode(*t, eval_seed_base + a.seed * 1000003ull + k)});
    if (!a.manifest.empty()) {
        std::ifstream in(a.manifest);
        if (!in) throw std::runtime_error("cannot read " + a.manifest);
        int taken = 0;
        for (const Instance& i : manifest_from_json(json::parse(in))) {
            if ((a.suite != "all" && find_task(i.task).suite != a.suite) || (!a.dimension.empty() && i.dimension != a.dimension))
                continue;
            if (a.max_instances > 0 && taken++ >= a.max_instances) break;
            jobs.push_back({instantiate(i), i.dimension, i.level});
        }
    }
    for (size_t i = 0; i < jobs.size(); ++i) jobs[i].id = int(i);
    if (!a.ids.empty()) {
        std::vector<Job> chosen;
        for (int id : a.ids) {
            if (id < 0 || id >= int(jobs.size()))
                throw std::runtime_error("--ids: episode " + std::to_string(id) + " is not in the list of " + std::to_string(jobs.size()));
            chosen.push_back(jobs[size_t(id)]);
        }
        jobs = chosen;
    }
    if (const auto [k, n] = parse_shard(a.shard); n > 1) {
        std::vector<Job> mine;
        for (const Job& j : jobs)
            if (j.id % n == k) mine.push_back(j);
        jobs = mine;
    }
    return jobs;
}

// what a resumed evaluation must share with the recorded one: the episodes and how they are run.
json eval_settings(const EvalArgs& a, const std::vector<Job>& jobs, const std::string& planner, const ExecRule& exec) {
    std::string episodes;  // (task, seed, dimension, level) of every job, hashed like a checkpoint
    for (const Job& j : jobs)
        episodes += j.ep.task->name + "/" + std::to_string(j.ep.seed) + "/" + j.dimension + "/" + std::to_string(j.level) + ";";
    const std::string hex = lit::content_hash_of(episodes);
    json s = {{"planner", planner}, {"n_exec", exec.actions}, {"size", a.size}, {"episodes", jobs.size()},
              {"jobs_hash", hex}, {"shard", a.shard}};
    if (exec.holding > 0) s["n_exec_holding"] = exec.holding;  // absent otherwise: records made before it resume
    return s;
}

// the nominal episodes' seed against the seed registry: warnings (a spent report seed again) for the record and
// the report, notes for stderr only. A manifest's instances are their own set and are not checked.
std::vector<std::string> seed_warnings(const EvalArgs& a, const std::vector<Job>& jobs) {
    if (std::none_of(jobs.begin(), jobs.end(), [](const Job& j) { return j.dimension == "nominal"; })) return {};
    const std::string fallback = "configs/eval/seeds.json";
    if (a.seed_registry.empty() && !fs::exists(fallback)) {
        std::fprintf(stderr, "note: no seed registry at %s (run from the repository's root or give --seed-registry): "
                             "spent report seeds are not checked\n", fallback.c_str());
        return {};
    }
    const SeedRegistry registry = SeedRegistry::load(a.seed_registry.empty() ? fallback : a.seed_registry);
    for (const std::string& n : registry.notes(a.seed)) std::fprintf(stderr, "note: %s\n", n.c_str());
    const std::vector<std::string> warnings = registry.warnings(a.seed);
    for (const std::string& w : warnings) std::fprintf(stderr, "WARNING: %s\n", w.c_str());
    return warnings;
}

// PREFIX.md, .json and .png from a whole evaluation's outcomes; extra: null, or an object of what else this run
// measured: "latency" (eval: the served policy's), "reference" (eval-local: ChunkDiff against a reference precision).
void write_reports(std::vector<Outcome> outcomes, const std::string& planner, const ExecRule& exec,
                   const std::vector<std::string>& warnings, const std::string& out, const json& extra, double seconds,
                   int videos) {
    std::sort(outcomes.begin(), outcomes.end(), [](const Outcome& x, const Outcome& y) { return x.id < y.id; });
    json summary = summarize(outcomes);
    summary["seconds_this_run"] = seconds;
    summary["planner"] = planner;
    summary["n_exec"] = exec.actions;
    if (exec.holding > 0) summary["n_exec_holding"] = exec.holding;
    if (!warnings.empty()) summary["warnings"] = warnings;
    std::set<std::string> versions;
    for (const auto& o : outcomes)
        if (!o.version.empty()) versions.insert(o.version);
    if (!versions.empty()) summary["policy_versions"] = versions;
    std::string md;
    for (const std::string& w : warnings) md += "**WARNING: " + w + "**\n\n";
    md += to_markdown(summary);
    char line[320];
    if (extra.contains("latency")) {
        const json& l = extra["latency"];
        std::snprintf(line, sizeof line,
                      "\nlatency over %zu requests: round trip p50 %.1f ms, p99 %.1f ms; server (queue + preprocess + "
                      "inference) p50 %.1f ms; mean batch size %.2f\n",
                      l["requests"].get<size_t>(), l["round_trip"]["p50_ms"].get<double>(),
                      l["round_trip"]["p99_ms"].get<double>(), l["server"]["p50_ms"].get<double>(),
                      l["mean_batch_size"].get<double>());
        md += line;
    }
    if (extra.contains("reference")) {
        const json& r = extra["reference"];
        std::snprintf(line, sizeof line,
                      "\nagainst the same checkpoint at %s on the %ld observations of this run: action difference max "
                      "%.3g, mean %.3g (mean |action| %.3g)\n",
                      r["precision"].get<std::string>().c_str(), r["observations"].get<long>(),
                      r["max_abs"].get<double>(), r["mean_abs"].get<double>(), r["mean_abs_reference"].get<double>());
        md += line;
        std::string dims = "per action dimension, max (mean):";
        for (size_t i = 0; i < r["max_abs_per_dim"].size(); ++i) {
            std::snprintf(line, sizeof line, "%s %.3g (%.3g)", i ? "," : "", r["max_abs_per_dim"][i].get<double>(),
                          r["mean_abs_per_dim"][i].get<double>());
            dims += line;
        }
        md += dims + "\n";
    }
    if (!extra.is_null()) summary.update(extra);
    std::ofstream(out + ".json") << summary.dump(2) << "\n";
    write_success_chart(summary, out + ".png");
    std::ofstream(out + ".md") << md;
    std::printf("%s\nwrote %s.md, %s.json and %s.png (success chart)%s\n", md.c_str(), out.c_str(), out.c_str(),
                out.c_str(), videos > 0 ? ", and rollout videos" : "");
}

// lit-sim merge: the shards' records (same settings but the shard, together every shard once) -> one report.
void merge(const std::vector<std::string>& records, const std::string& out) {
    if (records.empty()) throw std::runtime_error("merge: give the shards' PREFIX.jsonl files");
    json first;
    std::vector<std::string> warnings;
    std::set<std::string> shards;
    std::vector<Outcome> all;
    std::set<int> ids;
    int of = 0;
    for (const auto& path : records) {
        std::ifstream in(path);
        std::string line;
        if (!in || !std::getline(in, line)) throw std::runtime_error("merge: cannot read " + path);
        json settings = json::parse(line).at("settings");
        const std::string shard = settings.value("shard", "");
        const int n = parse_shard(shard).second;
        if (n < 2) throw std::runtime_error("merge: " + path + " is not a shard (no --shard K/N)");
        if (!shards.insert(shard).second) throw std::runtime_error("merge: shard " + shard + " given twice");
        settings.erase("shard"), settings.erase("episodes"), settings.erase("jobs_hash");
        if (first.is_null()) first = settings, of = n;
        else if (settings != first || n != of)
            throw std::runtime_error("merge: " + path + " comes from another evaluation (" + settings.dump() + ")");
        const EvalRecord record(path, json::parse(line).at("settings"));  // named: done() refers into it
        for (const auto& w : record.warnings())
            if (std::find(warnings.begin(), warnings.end(), w) == warnings.end()) warnings.push_back(w);
        for (const auto& o : record.done()) {
            if (!ids.insert(o.id).second) throw std::runtime_error("merge: episode " + std::to_string(o.id) + " appears twice");
            all.push_back(o);
        }
    }
    if (int(shards.size()) != of)
        throw std::runtime_error("merge: " + std::to_string(shards.size()) + " of " + std::to_string(of) + " shards given");
    write_reports(all, first.at("planner").get<std::string>(),
                  ExecRule(first.at("n_exec").get<int>(), first.value("n_exec_holding", 0)), warnings, out, json(), 0, 0);
}

// the episodes of eval-local and eval: the same jobs, the same loop, only the planner differs. Every finished
// episode is appended to PREFIX.jsonl at once; the same command again resumes from it (EvalRecord), and the
// reports (PREFIX.md, .json, .png) are derived from all its records.
// extra: more to report after the episodes ran (the served policy's latency), as json, or null.
// Returns false when stopped (Ctrl-C) before every episode ran.
bool run_and_report(const EvalArgs& a, const PlannerFactory& make, const std::string& planner, const ExecRule& exec,
                    const std::function<json()>& extra = {}) {
    const std::vector<Job> all = make_jobs(a);
    EvalRecord record(a.out + ".jsonl", eval_settings(a, all, planner, exec), seed_warnings(a, all));
    std::set<int> recorded;
    for (const auto& o : record.done()) recorded.insert(o.id);
    std::vector<Job> jobs;
    for (const Job& j : all)
        if (!recorded.count(j.id)) jobs.push_back(j);
    if (!recorded.empty())
        std::fprintf(stderr, "resuming %s.jsonl: %zu of %zu episodes recorded, %zu to run\n", a.out.c_str(),
                     recorded.size(), all.size(), jobs.size());
    auto t0 = std::chrono::steady_clock::now();
    evaluate(jobs, make, exec, a.jobs, a.size, true, a.videos, a.out, [&](const Outcome& o) { record.append(o); });
    const std::vector<Outcome>& outcomes = record.done();
    if (outcomes.size() < all.size()) {
        std::fprintf(stderr, "stopped: %zu of %zu episodes recorded in %s.jsonl; run the same command to finish\n",
                     outcomes.size(), all.size(), a.out.c_str());
        return false;
    }
    write_reports(outcomes, planner, exec, record.warnings(), a.out, extra && !jobs.empty() ? extra() : json(),
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), a.videos);
    return true;
}

bool eval_local(const EvalArgs& a) {
    if (a.expert == !a.checkpoint.empty()) throw std::runtime_error("give exactly one of --checkpoint and --expert");
    if (a.size == 0 && !a.expert) throw std::runtime_error("--size 0 (no cameras) only suits the scripted expert");
    if (a.expert)
        return run_and_report(a, [seed = a.seed](const Env& env) { return std::make_unique<ExpertPlanner>(env, seed); },
                              "scripted expert", 1);
    const lit::Precision precision = lit::parse_precision(a.precision);
    auto policy = lit::Policy::load(a.checkpoint, {}, lit::CheckpointStorage::mapped, precision);
    const std::string version = lit::content_hash(a.checkpoint);
    std::shared_ptr<const lit::Policy> reference;
    auto diff = std::make_shared<ChunkDiff>();
    if (!a.reference_precision.empty())
        reference = lit::Policy::load(a.checkpoint, {}, lit::CheckpointStorage::mapped,
                                      lit::parse_precision(a.reference_precision));
    auto threads = std::make_shared<lit::EngineThreads>(lit::parse_threads(a.threads, "--threads"));
    std::fprintf(stderr, "%s (shared by %d robots)\n", threads->describe().c_str(), a.jobs);
    // fp32 keeps the label of the records made before --precision existed, so that they resume
    const std::string planner = "checkpoint " + version + (precision == lit::Precision::fp32 ? "" : " at " + a.precision);
    return run_and_report(
        a,
        [=, jobs = a.jobs](const Env&) {
            auto p = std::make_unique<PolicyPlanner>(policy, version, threads, jobs);
            if (reference) p->compare_with(reference, diff);
            return p;
        },
        planner, ExecRule(a.exec, a.exec_holding),
        [&]() -> json {
            if (!reference) return nullptr;
            json r = diff->summary();
            r["precision"] = a.reference_precision;
            return {{"reference", r}};
        });
}

// lit-sim intervene: one episode clean and under each intervention (paper Fig. 5): a table, PREFIX.json, PREFIX.png.
void intervene_report(const std::string& task, uint64_t seed, Planner& planner, int n_exec, int size, const std::string& out) {
    Env env(size);
    const std::vector<Trajectory> runs = intervene(env, find_task(task), seed, planner, n_exec);
    json j = json::array();
    std::printf("%-11s %-8s %6s %15s  %s\n", "run", "outcome", "steps", "from clean (mm)", "instruction");
    for (const Trajectory& r : runs) {
        const double mm = 1000 * trajectory_distance(r, runs.front());
        std::printf("%-11s %-8s %6d %15.1f  %s\n", r.name.c_str(), r.result.success ? "success" : "failure", r.result.steps, mm,
                    r.instruction.c_str());
        json path = json::array();
        for (const auto& p : r.grip) path.push_back({p[0], p[1], p[2]});
        j.push_back({{"intervention", r.name}, {"instruction", r.instruction}, {"success", r.result.success},
                     {"steps", r.result.steps}, {"failure", r.result.failure}, {"distance_to_clean_m", mm / 1000},
                     {"grip", path}});
    }
    if (fs::path(out).has_parent_path()) fs::create_directories(fs::path(out).parent_path());
    std::ofstream(out + ".json") << json{{"task", task}, {"seed", seed}, {"planner", planner.version()}, {"n_exec", n_exec},
                                         {"size", size}, {"runs", j}}.dump(1) << "\n";
    plot_trajectories(runs, out + ".png");
    std::printf("wrote %s.json and %s.png\n", out.c_str(), out.c_str());
}

#ifdef LIT_SIM_REMOTE
struct RemoteArgs {
    std::string vendor = lit::wire::to_string(lit::wire::default_vendor()), fastdds_profiles = "configs/qos/fastdds_loopback.xml",
                cyclone_config = "configs/qos/cyclone_loopback.xml", model, protocol = "dds", uri = "ws://127.0.0.1:8000";
    int domain = 0, timeout_ms = 2000, wait_ms = 10000;
};

lit::wire::Options dds_options(const RemoteArgs& r) {
    return {.vendor = lit::wire::parse_vendor(r.vendor), .domain = r.domain, .fastdds_profiles = r.fastdds_profiles,
            .cyclone_config = r.cyclone_config};
}

// every simulated robot is its own lit::Client (own id, own requests); they share one DDS participant.
bool eval_remote(const EvalArgs& a, const RemoteArgs& r) {
    if (a.size == 0) throw std::runtime_error("the served policy needs images: --size 0 is for the scripted expert");
    if (r.protocol == "openpi") {  // each robot its own WebSocket connection, as openpi's clients are
        const char* key = std::getenv("LIT_API_KEY");
        auto connect = [&] {
            return std::make_unique<lit::OpenpiClient>(lit::OpenpiClientOptions{
                .uri = r.uri, .api_key = key ? key : "", .keys = {}, .send_seed = true,
                .timeout = std::chrono::milliseconds(r.timeout_ms), .wait = std::chrono::milliseconds(r.wait_ms)});
        };
        const std::string model = connect()->model().name();
        LatencyLog latency;
        return run_and_report(
            a, [&](const Env&) { return std::make_unique<ClientPlanner>(connect(), &latency); },
            "lit-server over openpi's WebSocket protocol, model " + model, ExecRule(a.exec, a.exec_holding),
            [&] { return json{{"latency", latency.summary()}}; });
    }
    const lit::wire::Options dds = dds_options(r);
    auto participant = lit::wire::Participant::create(dds);
    auto client = [&] {
        return std::make_unique<lit::Client>(lit::ClientOptions{
            .dds = dds, .participant = participant, .client_id = {}, .model = r.model, .timeout = std::chrono::milliseconds(r.timeout_ms)});
    };
    if (!client()->wait_for_server(std::chrono::milliseconds(r.wait_ms)))
        throw std::runtime_error("no lit-server on " + r.vendor + " domain " + std::to_string(r.domain));
    LatencyLog latency;
    return run_and_report(
        a,
        [&](const Env&) {
            auto c = client();
            c->wait_for_server(std::chrono::milliseconds(r.wait_ms));
            return std::make_unique<ClientPlanner>(std::move(c), &latency);
        },
        "lit-server " + (r.model.empty() ? std::string("default model") : r.model), ExecRule(a.exec, a.exec_holding),
        [&] { return json{{"latency", latency.summary()}}; });
}
#endif

void render(const std::string& task, uint64_t seed, const std::string& manifest, const std::string& instance, int size,
            int repeat, const std::string& out) {
    Episode ep = make_episode(find_task(task), seed);
    if (!manifest.empty()) {
        std::ifstream in(manifest);
        bool found = false;
        for (const Instance& i : manifest_from_json(json::parse(in)))
            if (i.id == instance) ep = instantiate(i), found = true;
        if (!found) throw std::runtime_error("no instance " + instance + " in " + manifest);
    }
    Env env(size);
    env.load(ep.scene);
    Obs o = env.observe();
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < repeat; ++i) env.observe();
    if (repeat > 0)
        std::printf("%.2f ms per observation (agentview + wrist, %dx%d), mean of %d\n",
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / repeat,
                    size, size, repeat);
    corrupt(ep.noise, o.agentview, o.size);
    fs::create_directories(out);
    for (auto [name, img] : {std::pair{"agentview", &o.agentview}, std::pair{"wrist", &o.wrist}}) {
        cv::Mat rgb(size, size, CV_8UC3, img->data()), bgr;
        cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
        cv::imwrite((fs::path(out) / (std::string(name) + ".png")).string(), bgr);
    }
    // the robot state beside the frames, comma-separated as lit-infer --state reads it
    std::ofstream state(fs::path(out) / "state.csv");
    const auto st = o.state();
    for (size_t i = 0; i < st.size(); ++i) state << (i ? "," : "") << st[i];
    state << "\n";
    std::printf("%s\n", ep.instruction.c_str());
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"lit-sim: LIBERO-style MuJoCo benchmark with LIBERO-Plus perturbations"};
    app.require_subcommand(1);

    CollectArgs ca;
    auto* c = app.add_subcommand("collect", "scripted demonstrations as LIBERO-layout HDF5, one file per task");
    c->add_option("--suite", ca.suite, "spatial, object, goal, long or all")->capture_default_str();
    c->add_option("--task", ca.task, "one task by name instead of a suite");
    c->add_option("--demos", ca.demos, "successful demonstrations per task")->capture_default_str();
    c->add_option("--out", ca.out, "output directory")->capture_default_str();
    c->add_option("--size", ca.size, "image side in pixels")->capture_default_str()->check(CLI::Range(8, 1024));
    c->add_option("--seed", ca.seed, "layout and expert seed")->capture_default_str();
    c->add_option("--slip-prob", ca.slip_prob,
                  "chance per grasp that the object slips away as the gripper closes (the expert then regrasps)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    c->add_option("--jobs", ca.jobs, "tasks collected in parallel")->capture_default_str();
    c->add_option("--takeover", ca.takeover,
                  "checkpoint that drives each attempt for a drawn number of steps before the expert takes over; "
                  "only the expert's steps are recorded (DAgger-style data from the policy's own states)")
        ->check(CLI::ExistingFile);
    c->add_option("--takeover-exec", ca.takeover_exec, "actions executed per policy chunk")
        ->capture_default_str()
        ->check(CLI::Range(1, 64));
    c->add_option("--takeover-horizon", ca.takeover_horizon,
                  "the switch step is drawn uniformly up to this fraction of the task's max_steps")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));

    std::string m_suite = "all", m_out = "configs/sim_perturb.json";
    int m_per_level = 1;
    uint64_t m_seed = 0;
    auto* m = app.add_subcommand("manifest", "perturbation instances: 7 dimensions x 5 levels x tasks x per-level");
    m->add_option("--suite", m_suite)->capture_default_str();
    m->add_option("--per-level", m_per_level, "instances per (dimension, level, task)")->capture_default_str();
    m->add_option("--seed", m_seed)->capture_default_str();
    m->add_option("--out", m_out)->capture_default_str();

    EvalArgs ea;
    auto eval_options = [&ea](CLI::App* e) {
        e->add_option("--manifest", ea.manifest, "perturbation manifest (lit-sim manifest)");
        e->add_option("--suite", ea.suite)->capture_default_str();
        e->add_option("--dimension", ea.dimension, "only this perturbation dimension");
        e->add_option("--max-instances", ea.max_instances, "at most this many manifest instances (0: all)");
        e->add_option("--episodes", ea.episodes, "unperturbed episodes per task (default 10, 0 with --manifest)");
        e->add_option("--exec", ea.exec, "actions executed from each chunk before replanning")
            ->capture_default_str()
            ->check(CLI::Range(1, 64));
        e->add_option("--exec-holding", ea.exec_holding,
                      "actions executed per chunk while the fingers hold something (carry and place); 0: --exec")
            ->check(CLI::Range(0, 64));
        e->add_option("--seed-registry", ea.seed_registry,
                      "which --seed values are spent report seeds (default: configs/eval/seeds.json when present)");
        e->add_option("--videos", ea.videos, "record the first N episodes run as PREFIX_<id>_<task>.avi, with a step trace in .csv");
        e->add_option("--ids", ea.ids, "run only these episode ids of the list (ids as in PREFIX.jsonl)")->delimiter(',');
        e->add_option("--shard", ea.shard, "K/N: run only episodes with id % N == K (one host of N; lit-sim merge)");
        e->add_option("--jobs", ea.jobs, "simulated robots in parallel")->capture_default_str();
        e->add_option("--size", ea.size, "image side in pixels; 0: no cameras (--expert only)")
            ->capture_default_str()
            ->check(CLI::Range(0, 1024));
        e->add_option("--seed", ea.seed)->capture_default_str();
        e->add_option("--out", ea.out, "report prefix: writes PREFIX.md and PREFIX.json")->capture_default_str();
    };
    auto* e = app.add_subcommand("eval-local", "evaluate a checkpoint in-process (lit::Policy, no DDS)");
    e->add_option("--checkpoint", ea.checkpoint, "LIT checkpoint (.safetensors)");
    e->add_flag("--expert", ea.expert, "evaluate the scripted expert instead (a reference for the episode loop)");
    e->add_option("--threads", ea.threads, "engine threads: auto (the cores other processes leave free) or a count")
        ->capture_default_str();
    e->add_option("--precision", ea.precision, "matrix products: fp32, or bf16 operands with fp32 accumulation")
        ->capture_default_str();
    e->add_option("--reference-precision", ea.reference_precision,
                  "also run the checkpoint at this precision on every observation and report how far its actions are");
    eval_options(e);
    std::string iv_task = "goal_red_cube_plate", iv_checkpoint, iv_out = "intervene";
    uint64_t iv_seed = 0;
    int iv_exec = 4, iv_size = 64;
    auto* iv = app.add_subcommand("intervene", "one episode clean, with a distractor, with the agentview blurred and with "
                                               "another goal: grip-point paths and their distance to the clean one");
    iv->add_option("--checkpoint", iv_checkpoint, "LIT checkpoint run in process; without it, the policy a lit-server serves");
    iv->add_option("--task", iv_task)->capture_default_str();
    iv->add_option("--seed", iv_seed, "layout seed of the episode")->capture_default_str();
    iv->add_option("--exec", iv_exec, "actions executed from each chunk before replanning")->capture_default_str();
    iv->add_option("--size", iv_size, "image side in pixels")->capture_default_str()->check(CLI::Range(8, 1024));
    iv->add_option("--out", iv_out, "writes PREFIX.json and PREFIX.png")->capture_default_str();
#ifdef LIT_SIM_REMOTE
    RemoteArgs ra;
    auto remote_options = [&ra](CLI::App* a) {
        a->add_option("--vendor", ra.vendor, "fastdds or cyclone")->capture_default_str();
        a->add_option("--domain", ra.domain, "DDS domain id")->capture_default_str();
        a->add_option("--fastdds-profiles", ra.fastdds_profiles)->capture_default_str();
        a->add_option("--cyclone-config", ra.cyclone_config)->capture_default_str();
        a->add_option("--model", ra.model, "model name; empty: the server's default");
        a->add_option("--timeout-ms", ra.timeout_ms, "per request attempt")->capture_default_str();
        a->add_option("--wait-ms", ra.wait_ms, "how long to wait for a server")->capture_default_str();
    };
    auto* ev = app.add_subcommand("eval", "evaluate the policy a lit-server serves, one DDS client per simulated robot");
    eval_options(ev);
    remote_options(ev);
    remote_options(iv);
    ev->add_option("--protocol", ra.protocol, "dds, or openpi: openpi's WebSocket protocol to --uri")
        ->check(CLI::IsMember({"dds", "openpi"}))
        ->capture_default_str();
    ev->add_option("--uri", ra.uri, "openpi server, ws://host:port[/model] (API key from $LIT_API_KEY)")->capture_default_str();
#endif

    auto* mg = app.add_subcommand("merge", "one report from the PREFIX.jsonl records of every --shard K/N of an evaluation");
    std::vector<std::string> mg_records;
    std::string mg_out = "sim_eval";
    mg->add_option("records", mg_records, "the shards' PREFIX.jsonl files")->required();
    mg->add_option("--out", mg_out, "report prefix")->capture_default_str();

    auto* tl = app.add_subcommand("tasks", "print the task names of a suite, one per line");
    std::string tl_suite = "all";
    tl->add_option("--suite", tl_suite)->capture_default_str();

    std::string r_task = "goal_red_cube_plate", r_manifest, r_instance, r_out = "sim_frames";
    uint64_t r_seed = 0;
    int r_size = 256, r_repeat = 0;
    auto* r = app.add_subcommand("render", "write an episode's first agentview and wrist frames as PNG");
    r->add_option("--task", r_task)->capture_default_str();
    r->add_option("--seed", r_seed)->capture_default_str();
    r->add_option("--manifest", r_manifest);
    r->add_option("--instance", r_instance, "instance id in the manifest");
    r->add_option("--size", r_size)->capture_default_str();
    r->add_option("--repeat", r_repeat, "render this many more observations and print the time per observation");
    r->add_option("--out", r_out)->capture_default_str();

    std::string p_out = "data/pretrain/train.hdf5";
    int p_scenes = 20000, p_size = 64;
    uint64_t p_seed = 1;
    auto* pd = app.add_subcommand("pretrain-data", "rendered scenes and questions for `lit-train pretrain` (docs/pretraining.md)");
    pd->add_option("--scenes", p_scenes)->capture_default_str()->check(CLI::Range(1, 10000000));
    pd->add_option("--seed", p_seed, "scene i is drawn from seed * 1000003 + i; use another seed for held-out data")
        ->capture_default_str();
    pd->add_option("--size", p_size, "image side in pixels")->capture_default_str()->check(CLI::Range(8, 1024));
    pd->add_option("--out", p_out)->capture_default_str();
    std::string p_source = "wide";
    pd->add_option("--source", p_source,
                   "wide (pretraining scenes), tasks (the tasks' layouts) or tasks:<dimension> (under a LIBERO-Plus shift)")
        ->capture_default_str();
    std::string p_phrasing = "train";
    pd->add_option("--phrasing", p_phrasing, "train (pretraining's templates) or heldout (the paraphrase gate's)")
        ->capture_default_str()->check(CLI::IsMember({phrasing_name(Phrasing::train), phrasing_name(Phrasing::heldout)}));

    LIT_CLI_PARSE(app, argc, argv);
    try {
        if (pd->parsed()) {
            if (fs::path(p_out).has_parent_path()) fs::create_directories(fs::path(p_out).parent_path());
            Env env(p_size);
            const auto t0 = std::chrono::steady_clock::now();
            const long n = write_pretrain_data(env, p_out, p_scenes, p_seed, p_source, phrasing_from_name(p_phrasing));
            std::printf("%d scenes, %ld questions written to %s in %.0f s\n", p_scenes, n, p_out.c_str(),
                        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        }
        if (mg->parsed()) merge(mg_records, mg_out);
        if (tl->parsed())
            for (const Task* t : suite_tasks(tl_suite)) std::printf("%s\n", t->name.c_str());
        if (c->parsed()) collect(ca);
        if (m->parsed()) {
            auto inst = make_manifest(suite_tasks(m_suite), m_per_level, m_seed);
            if (fs::path(m_out).has_parent_path()) fs::create_directories(fs::path(m_out).parent_path());
            std::ofstream(m_out) << manifest_to_json(inst, m_seed).dump(1) << "\n";
            std::printf("%zu instances written to %s\n", inst.size(), m_out.c_str());
        }
        // Ctrl-C: the episodes in progress finish and are recorded, then the report says what is left;
        // a second Ctrl-C ends the process at once
        std::signal(SIGINT, on_interrupt);
        std::signal(SIGTERM, on_interrupt);
        if (e->parsed() && !eval_local(ea)) return 130;
#ifdef LIT_SIM_REMOTE
        if (ev->parsed() && !eval_remote(ea, ra)) return 130;
#endif
        if (r->parsed()) render(r_task, r_seed, r_manifest, r_instance, r_size, r_repeat, r_out);
        if (iv->parsed()) {
            std::unique_ptr<Planner> planner;
            if (!iv_checkpoint.empty()) {
                planner = std::make_unique<PolicyPlanner>(lit::Policy::load(iv_checkpoint), lit::content_hash(iv_checkpoint));
            } else {
#ifdef LIT_SIM_REMOTE
                auto client = std::make_unique<lit::Client>(lit::ClientOptions{
                    .dds = dds_options(ra), .participant = {}, .client_id = {}, .model = ra.model, .timeout = std::chrono::milliseconds(ra.timeout_ms)});
                if (!client->wait_for_server(std::chrono::milliseconds(ra.wait_ms)))
                    throw std::runtime_error("no lit-server on " + ra.vendor + " domain " + std::to_string(ra.domain));
                planner = std::make_unique<ClientPlanner>(std::move(client));
#else
                throw std::runtime_error("intervene: give --checkpoint (this lit-sim is built without the DDS client)");
#endif
            }
            intervene_report(iv_task, iv_seed, *planner, iv_exec, iv_size, iv_out);
        }
    } catch (const std::exception& ex) {
        std::fprintf(stderr, "lit-sim: %s\n", ex.what());
        return 1;
    }
    return 0;
}
