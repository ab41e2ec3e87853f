// lit-train: trains a LIT variant from LIBERO-style HDF5 demonstrations, or writes synthetic ones.
//
//   lit-train train --config configs/train/lit.yaml --data task1.hdf5 task2.hdf5 --out runs/lit
//   lit-train train --config configs/train/lit.yaml --data ... --out runs/lit --resume
//   lit-train synth --out demo.hdf5 --demos 20 --steps 40
//   lit-train probe --checkpoint runs/lit/stage1.safetensors --data task1.hdf5 task2.hdf5 --json probe.json
#include "pretrain.h"
#include "probe.h"
#include "synthetic.h"
#include "trainer.h"

#include "lit/cli.h"
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <malloc.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

namespace {
void on_interrupt(int) { lit::train::request_stop(); }

// a TCP port that was free a moment ago on loopback (the kernel picks it)
int free_port() {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET, a.sin_addr.s_addr = htonl(INADDR_LOOPBACK), a.sin_port = 0;
    socklen_t len = sizeof a;
    if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0)
        throw lit::Error("--nproc: cannot find a free loopback port");
    close(fd);
    return ntohs(a.sin_port);
}

// removes "--name VALUE" / "--name=VALUE" from an argument list
void drop_option(std::vector<std::string>& args, const std::string& name) {
    for (size_t i = 0; i < args.size();) {
        if (args[i] == name) args.erase(args.begin() + long(i), args.begin() + long(std::min(i + 2, args.size())));
        else if (args[i].rfind(name + "=", 0) == 0) args.erase(args.begin() + long(i));
        else ++i;
    }
}

pid_t spawn(const std::vector<std::string>& args) {
    std::vector<char*> cargv;
    for (const auto& a : args) cargv.push_back(const_cast<char*>(a.c_str()));
    cargv.push_back(nullptr);
    const pid_t pid = fork();
    if (pid == 0) {
        prctl(PR_SET_PDEATHSIG, SIGTERM);  // a rank never outlives the launcher
        execv("/proc/self/exe", cargv.data());
        _exit(127);
    }
    if (pid < 0) throw lit::Error("--nproc: fork failed");
    return pid;
}
}  // namespace

int main(int argc, char** argv) {
    // OpenMP threads that spin while waiting made steps up to 20x slower on this shared 2-core machine
    // (docs/performance.md); libgomp reads the policy when it loads, so re-exec once with it set.
    // OMP_WAIT_POLICY=ACTIVE in the environment keeps spinning (best on an idle machine).
    // Debian's LibTorch multiplies with OpenBLAS, whose own pthread pool (not the OpenMP team --threads sets)
    // busy-waits too: with it at one thread a --threads 1 step ran 1.4-1.7x faster beside other work
    // (docs/performance.md, "Training"). OPENBLAS_NUM_THREADS in the environment is kept.
    if (!std::getenv("OMP_WAIT_POLICY") || !std::getenv("OPENBLAS_NUM_THREADS")) {
        setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
        setenv("OPENBLAS_NUM_THREADS", "1", 0);
        execv("/proc/self/exe", argv);  // returns only on failure: then run as we are
    }
    // every step frees and reallocates the same activations and gradients, many above glibc's default 128 KiB
    // mmap threshold (which then adapts upward only for blocks freed): each came back from the kernel as fresh
    // zeroed pages, and the page faults cost 30% of a Stage-2 step here (docs/performance.md, "Training"). Keep
    // blocks up to 32 MiB on the heap and never trim it: the trainer holds its peak working set instead.
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
    mallopt(M_TOP_PAD, 64 << 20);
    CLI::App app{"lit-train: Latent Interface Training of LIT policies (LibTorch)"};
    app.require_subcommand(1);

    auto* train_cmd = app.add_subcommand("train", "train a variant (configs/train/*.yaml)");
    std::string config_path, model_path, init_path, precision;
    lit::train::TrainOptions opt;
    int64_t steps = -1, checkpoint_every = -1;
    int batch_size = -1, flow_samples = -1, log_every = -1;
    int64_t seed = -1;
    bool no_progress = false, flip = false;
    train_cmd->add_option("--config", config_path, "training config yaml")->required()->check(CLI::ExistingFile);
    train_cmd->add_option("--data", opt.data_files, "HDF5 files, one per task")->required()->check(CLI::ExistingFile);
    train_cmd->add_option("--out", opt.out_dir, "run directory (checkpoints, log, loss.png)")->required();
    train_cmd->add_option("--model", model_path, "model yaml replacing the config's sizes")->check(CLI::ExistingFile);
    train_cmd->add_option("--init", init_path, "policy checkpoint the first stage starts from (replaces the config's init)")
        ->check(CLI::ExistingFile);
    train_cmd->add_option("--steps", steps, "total optimisation steps over all stages");
    train_cmd->add_option("--batch-size", batch_size, "observations per step");
    train_cmd->add_option("--flow-samples", flow_samples, "flow samples per observation");
    train_cmd->add_option("--seed", seed, "seed of initialisation and sampling");
    train_cmd->add_option("--precision", precision, "the layers' products: fp32, or bf16 with fp32 accumulation (replaces the config's)")
        ->check(CLI::IsMember({"fp32", "bf16"}));
    train_cmd->add_option("--log-every", log_every, "steps per log line");
    train_cmd->add_option("--checkpoint-every", checkpoint_every, "steps per periodic checkpoint");
    train_cmd->add_option("--stop-after", opt.stop_after, "stop after this global step, resumable (time-boxed runs)");
    train_cmd->add_option("--device", opt.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
    train_cmd->add_option("--threads", opt.threads, "intra-op threads (0: one per core)");
    train_cmd->add_flag("--resume", opt.resume, "continue the interrupted run in --out");
    train_cmd->add_flag("--flip-images", flip, "rotate images 180 degrees at load (LIBERO's renders)");
    train_cmd->add_flag("--no-progress", no_progress, "no progress bar");
    train_cmd->add_option("--profile", opt.profile_path, "write a Chrome trace of every op of a few steps (after 3 warm-up steps)");
    train_cmd->add_option("--profile-steps", opt.profile_steps, "steps the --profile trace covers")->check(CLI::Range(1, 1000));
    int nproc = 1;
    train_cmd->add_option("--world-size", opt.world_size, "data-parallel ranks in all (torch.distributed, Gloo)")
        ->check(CLI::Range(1, 1024));
    train_cmd->add_option("--rank", opt.rank, "this process's rank, 0 .. world-size - 1");
    train_cmd->add_option("--master", opt.master, "HOST:PORT of rank 0's rendezvous store")->capture_default_str();
    train_cmd->add_option("--nproc", nproc, "start this many local ranks (a free loopback port, one process each)")
        ->check(CLI::Range(1, 64));

    auto* synth_cmd = app.add_subcommand("synth", "write a synthetic LIBERO-layout HDF5 file");
    std::string synth_out;
    lit::train::SyntheticSpec spec;
    synth_cmd->add_option("--out", synth_out, "output file")->required();
    synth_cmd->add_option("--instruction", spec.instruction, "language instruction");
    synth_cmd->add_option("--demos", spec.demos, "demonstrations")->check(CLI::Range(1, 1000000));
    synth_cmd->add_option("--steps", spec.steps, "steps per demonstration")->check(CLI::Range(1, 1000000));
    // the target is drawn as a square of a few pixels: below 8 it no longer fits
    synth_cmd->add_option("--image-size", spec.image_size, "stored image side")->check(CLI::Range(8, 1024));
    synth_cmd->add_option("--seed", spec.seed, "seed");

    auto* pre_cmd = app.add_subcommand("pretrain", "pretrain the backbone on lit-sim pretrain-data scenes (docs/pretraining.md)");
    std::string pre_config;
    std::vector<std::string> pre_train, pre_heldout;
    lit::train::PretrainOptions pre;
    int64_t pre_steps = -1;
    std::string pre_model;
    bool pre_quiet = false;
    pre_cmd->add_option("--config", pre_config, "pretraining yaml (configs/pretrain/conv64.yaml)")->required()->check(CLI::ExistingFile);
    pre_cmd->add_option("--data", pre_train, "pretrain-data HDF5 files to train on")->required()->check(CLI::ExistingFile);
    pre_cmd->add_option("--heldout", pre_heldout, "pretrain-data HDF5 files of other seeds, for the report")
        ->required()->check(CLI::ExistingFile);
    pre_cmd->add_option("--out", pre.out_dir, "run directory: backbone.safetensors, pretrain_report.json, log")->required();
    pre_cmd->add_option("--steps", pre_steps, "optimisation steps");
    pre_cmd->add_option("--model", pre_model, "model yaml replacing the config's sizes")->check(CLI::ExistingFile);
    std::vector<std::string> pre_reports;
    pre_cmd->add_option("--report", pre_reports, "NAME=FILE: a further held-out set for the final report (repeatable)");
    pre_cmd->add_option("--eval-every", pre.eval_every, "steps per held-out evaluation in the log")->capture_default_str();
    pre_cmd->add_option("--position-weight", pre.position_weight, "weight of the regressed positions (metres) in the loss")->capture_default_str();
    pre_cmd->add_option_function<std::string>("--answer-from", [&](const std::string& v) { pre.answer_from = lit::train::answer_from_name(v); },
                                              "pooled: the answers from one learned query; pointed: also from the rows the head "
                                              "points at, every referent pointed at (docs/pretraining.md)")
        ->check(CLI::IsMember({"pooled", "pointed"}))->default_str("pooled");
    pre_cmd->add_flag("--freeze-backbone", pre.freeze_backbone,
                      "the gates' random-backbone control: the backbone stays at its initialisation, only the head learns");
    pre_cmd->add_option("--stop-after", pre.stop_after, "stop after this step, resumable (time-boxed runs)");
    pre_cmd->add_option("--device", pre.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
    pre_cmd->add_option("--threads", pre.threads, "intra-op threads (0: one per core)");
    pre_cmd->add_flag("--resume", pre.resume, "continue the interrupted run in --out");
    pre_cmd->add_flag("--no-progress", pre_quiet, "no log line per logged step on stderr");

    auto* probe_cmd = app.add_subcommand("probe", "per-dimension flow loss and sampled-chunk error of a checkpoint on fixed draws");
    std::string probe_ckpt, probe_json;
    std::vector<std::string> probe_data;
    lit::train::ProbeOptions probe;
    bool probe_withhold = false;
    int probe_threads = 0;
    probe_cmd->add_option("--checkpoint", probe_ckpt, "policy checkpoint of any stage (stage1.safetensors keeps its goal encoder)")
        ->required()->check(CLI::ExistingFile);
    probe_cmd->add_option("--data", probe_data, "HDF5 demonstrations, one file per task")->required()->check(CLI::ExistingFile);
    probe_cmd->add_option("--samples", probe.samples, "samples drawn (fixed by --seed)")->capture_default_str();
    probe_cmd->add_option("--seed", probe.seed, "seed of the samples, tau, eps and the sampler's noise")->capture_default_str();
    probe_cmd->add_flag("--withhold-goal", probe_withhold, "replace g by the mean state (a goal-conditioned policy only)");
    probe_cmd->add_option("--json", probe_json, "write the result here (else stdout)");
    probe_cmd->add_option("--threads", probe_threads, "intra-op threads (0: one per core)");

    LIT_CLI_PARSE(app, argc, argv);
    try {
        if (*pre_cmd) {
            lit::train::TrainConfig cfg = lit::train::train_config_from_yaml_file(pre_config);
            if (pre_steps > 0) cfg.steps = pre_steps;
            if (!pre_model.empty()) cfg.model = lit::config_from_yaml_file(pre_model);
            pre.progress = !pre_quiet;
            for (const std::string& r : pre_reports) {
                const auto eq = r.find('=');
                if (eq == std::string::npos || eq == 0) throw lit::Error("--report " + r + ": expected NAME=FILE");
                pre.report_sets.emplace_back(r.substr(0, eq), r.substr(eq + 1));
            }
            std::signal(SIGINT, on_interrupt);
            std::signal(SIGTERM, on_interrupt);
            const auto r = lit::train::run_pretraining(cfg, pre_train, pre_heldout, pre);
            if (r.stopped) return 130;
            spdlog::info("pretrained backbone: {}; held out: {}", r.checkpoint, r.report["heldout"].dump());
            return 0;
        }
        if (*probe_cmd) {
            if (probe_threads > 0) at::set_num_threads(probe_threads);
            auto loaded = lit::train::load_torch_policy(probe_ckpt);
            if (probe_withhold && !loaded.policy->goal_encoder)
                throw lit::Error("--withhold-goal: " + probe_ckpt + " has no goal encoder (not a Stage-1 checkpoint)");
            probe.goal = probe_withhold ? lit::train::ProbeGoal::withheld : lit::train::ProbeGoal::given;
            lit::train::Dataset data = lit::train::Dataset::load(probe_data, {}, loaded.policy->c, loaded.policy->c.uses_images());
            data.set_vocabulary(loaded.vocabulary);
            const auto r = lit::train::probe_policy(loaded.policy, data, loaded.norm, probe);
            nlohmann::json j = r.to_json();
            j["checkpoint"] = probe_ckpt, j["goal"] = probe_withhold ? "withheld" : "given", j["seed"] = probe.seed;
            if (probe_json.empty()) std::printf("%s\n", j.dump(1).c_str());
            else std::ofstream(probe_json) << j.dump(1) << "\n";
            return 0;
        }
        if (*synth_cmd) {
            lit::train::write_synthetic_libero(synth_out, spec);
            spdlog::info("wrote {}: {} demos of {} steps", synth_out, spec.demos, spec.steps);
            return 0;
        }
        lit::train::TrainConfig cfg = lit::train::train_config_from_yaml_file(config_path);
        if (!model_path.empty()) {
            // keep the variant's conditioning per stage, take the sizes from the model file
            cfg.model = lit::config_from_yaml_file(model_path);
        }
        if (!init_path.empty()) cfg.init = init_path;
        if (steps > 0) cfg.steps = steps;
        if (batch_size > 0) cfg.batch_size = batch_size;
        if (flow_samples > 0) cfg.flow_samples_per_obs = flow_samples;
        if (seed >= 0) cfg.seed = uint64_t(seed);
        if (log_every > 0) cfg.log_every = log_every;
        if (checkpoint_every > 0) cfg.checkpoint_every = checkpoint_every;
        if (flip) cfg.data.flip_images = true;
        if (!precision.empty()) cfg.precision = lit::parse_precision(precision);
        opt.progress = !no_progress;
        std::signal(SIGINT, on_interrupt);
        std::signal(SIGTERM, on_interrupt);
        std::vector<pid_t> children;
        if (nproc > 1) {
            // this process is rank 0; ranks 1.. are this command again with --rank r (same flags, same data)
            opt.world_size = nproc, opt.rank = 0, opt.master = "127.0.0.1:" + std::to_string(free_port());
            for (int r = 1; r < nproc; ++r) {
                std::vector<std::string> args(argv, argv + argc);
                drop_option(args, "--nproc");
                for (const std::string& a : {std::string("--world-size"), std::to_string(nproc), std::string("--rank"),
                                             std::to_string(r), std::string("--master"), opt.master,
                                             std::string("--no-progress")})
                    args.push_back(a);
                children.push_back(spawn(args));
            }
        }
        struct Reap {
            std::vector<pid_t>& pids;
            ~Reap() {  // a failed rank 0 takes its local ranks with it; a finished one waits for them
                for (pid_t p : pids)
                    if (std::uncaught_exceptions() > 0) kill(p, SIGTERM);
                for (pid_t p : pids) waitpid(p, nullptr, 0);
            }
        } reap{children};
        const auto result = lit::train::run_training(cfg, opt);
        for (const auto& t : result.timing)
            spdlog::info("timing {}: {:.4f} s/step, {:.1f} samples/s ({} flow samples each), {} timed steps", t.stage,
                         t.seconds_per_step, t.samples_per_s, cfg.flow_samples_per_obs, t.steps);
        if (result.stopped) return 130;
        spdlog::info("final checkpoint: {}", result.final_checkpoint);
    } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
        return 1;
    }
    return 0;
}
