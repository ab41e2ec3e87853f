// lit-train: trains a LIT variant from LIBERO-style HDF5 demonstrations, or writes synthetic ones.
//
//   lit-train train --config configs/train/lit.yaml --data task1.hdf5 task2.hdf5 --out runs/lit
//   lit-train train --config configs/train/lit.yaml --data ... --out runs/lit --resume
//   lit-train synth --out demo.hdf5 --demos 20 --steps 40
#include "synthetic.h"
#include "trainer.h"

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <csignal>
#include <cstdlib>

namespace {
void on_interrupt(int) { lit::train::request_stop(); }
}  // namespace

int main(int argc, char** argv) {
    // OpenMP threads that spin while waiting made steps up to 20x slower on this shared 2-core machine
    // (docs/performance.md); libgomp reads the policy when it loads, so re-exec once with it set.
    // OMP_WAIT_POLICY=ACTIVE in the environment keeps spinning (best on an idle machine).
    if (!std::getenv("OMP_WAIT_POLICY")) {
        setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
        execv("/proc/self/exe", argv);  // returns only on failure: then run as we are
    }
    CLI::App app{"lit-train: Latent Interface Training of LIT policies (LibTorch)"};
    app.require_subcommand(1);

    auto* train_cmd = app.add_subcommand("train", "train a variant (configs/train/*.yaml)");
    std::string config_path, model_path;
    lit::train::TrainOptions opt;
    int64_t steps = -1, checkpoint_every = -1;
    int batch_size = -1, flow_samples = -1, log_every = -1;
    int64_t seed = -1;
    bool no_progress = false, flip = false;
    train_cmd->add_option("--config", config_path, "training config yaml")->required()->check(CLI::ExistingFile);
    train_cmd->add_option("--data", opt.data_files, "HDF5 files, one per task")->required()->check(CLI::ExistingFile);
    train_cmd->add_option("--out", opt.out_dir, "run directory (checkpoints, log, loss.png)")->required();
    train_cmd->add_option("--model", model_path, "model yaml replacing the config's sizes")->check(CLI::ExistingFile);
    train_cmd->add_option("--steps", steps, "total optimisation steps over all stages");
    train_cmd->add_option("--batch-size", batch_size, "observations per step");
    train_cmd->add_option("--flow-samples", flow_samples, "flow samples per observation");
    train_cmd->add_option("--seed", seed, "seed of initialisation and sampling");
    train_cmd->add_option("--log-every", log_every, "steps per log line");
    train_cmd->add_option("--checkpoint-every", checkpoint_every, "steps per periodic checkpoint");
    train_cmd->add_option("--stop-after", opt.stop_after, "stop after this global step, resumable (time-boxed runs)");
    train_cmd->add_option("--device", opt.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
    train_cmd->add_option("--threads", opt.threads, "intra-op threads (0: one per core)");
    train_cmd->add_flag("--resume", opt.resume, "continue the interrupted run in --out");
    train_cmd->add_flag("--flip-images", flip, "rotate images 180 degrees at load (LIBERO's renders)");
    train_cmd->add_flag("--no-progress", no_progress, "no progress bar");

    auto* synth_cmd = app.add_subcommand("synth", "write a synthetic LIBERO-layout HDF5 file");
    std::string synth_out;
    lit::train::SyntheticSpec spec;
    synth_cmd->add_option("--out", synth_out, "output file")->required();
    synth_cmd->add_option("--instruction", spec.instruction, "language instruction");
    synth_cmd->add_option("--demos", spec.demos, "demonstrations");
    synth_cmd->add_option("--steps", spec.steps, "steps per demonstration");
    synth_cmd->add_option("--image-size", spec.image_size, "stored image side");
    synth_cmd->add_option("--seed", spec.seed, "seed");

    CLI11_PARSE(app, argc, argv);
    try {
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
        if (steps > 0) cfg.steps = steps;
        if (batch_size > 0) cfg.batch_size = batch_size;
        if (flow_samples > 0) cfg.flow_samples_per_obs = flow_samples;
        if (seed >= 0) cfg.seed = uint64_t(seed);
        if (log_every > 0) cfg.log_every = log_every;
        if (checkpoint_every > 0) cfg.checkpoint_every = checkpoint_every;
        if (flip) cfg.data.flip_images = true;
        opt.progress = !no_progress;
        std::signal(SIGINT, on_interrupt);
        std::signal(SIGTERM, on_interrupt);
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
