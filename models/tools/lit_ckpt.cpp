// lit-ckpt: write a randomly initialised checkpoint for a config, describe a checkpoint, or average policies.
#include "lit/policy.h"

#include "lit/cli.h"
#include <nlohmann/json.hpp>

#include <fstream>
#include <iostream>

namespace {

std::vector<std::string> read_lines(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw lit::Error("cannot read " + path);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);)
        if (!line.empty()) lines.push_back(line);
    return lines;
}

// the mean of every tensor of policies that share one architecture, vocabulary and normalisation (weight
// averaging of runs from one start, a "model soup"); metadata from the first, plus where the mean came from.
void average(const std::vector<std::string>& paths, const std::string& out) {
    if (paths.size() < 2) throw lit::Error("average needs at least two checkpoints");
    std::vector<std::shared_ptr<const lit::Policy>> policies;
    for (const auto& p : paths) policies.push_back(lit::Policy::load(p));
    const auto& first = policies[0]->checkpoint();
    for (size_t i = 1; i < policies.size(); ++i) {
        const auto& other = policies[i]->checkpoint();
        for (const char* key : {"config", "normalization", "vocabulary"}) {
            const auto a = first.metadata().find(key), b = other.metadata().find(key);
            if ((a == first.metadata().end()) != (b == other.metadata().end()) ||
                (a != first.metadata().end() && a->second != b->second))
                throw lit::Error(paths[i] + " has another " + key + " than " + paths[0] + ": only policies of one run's family average");
        }
        if (other.tensors().size() != first.tensors().size())
            throw lit::Error(paths[i] + " holds " + std::to_string(other.tensors().size()) + " tensors, " + paths[0] + " " +
                             std::to_string(first.tensors().size()));
    }
    std::vector<std::vector<float>> means;
    std::vector<lit::TensorData> tensors;
    means.reserve(first.tensors().size());
    for (const auto& [name, t] : first.tensors()) {
        std::vector<float>& mean = means.emplace_back(t.data, t.data + t.numel);
        for (size_t i = 1; i < policies.size(); ++i) {
            const lit::TensorView& o = policies[i]->checkpoint().tensor(name);  // throws if missing
            if (o.shape != t.shape) throw lit::Error(name + " has another shape in " + paths[i] + " than in " + paths[0]);
            for (size_t k = 0; k < t.numel; ++k) mean[k] += o.data[k];
        }
        for (float& v : mean) v /= float(policies.size());
        tensors.push_back({name, t.shape, mean});
    }
    auto metadata = first.metadata();
    nlohmann::json from = nlohmann::json::array();
    for (const auto& p : paths) from.push_back(lit::content_hash(p));
    metadata["averaged_from"] = from.dump();
    lit::write_checkpoint(out, tensors, metadata);
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"lit-ckpt: LIT checkpoint tool"};
    app.require_subcommand(1);

    auto* init = app.add_subcommand("init", "write a randomly initialised checkpoint");
    std::string config_path, vocab_path = "configs/models/vocab.txt", out_path;
    std::vector<std::string> overrides;
    uint64_t seed = 0;
    init->add_option("--config", config_path, "model config YAML")->required()->check(CLI::ExistingFile);
    init->add_option("--vocab", vocab_path, "vocabulary, one word per line, <unk> first")->check(CLI::ExistingFile);
    init->add_option("--out", out_path, "checkpoint to write")->required();
    init->add_option("--seed", seed, "random seed");
    init->add_option("--set", overrides, "override a config key, e.g. --set conditioning=baseline");

    auto* info = app.add_subcommand("info", "validate a checkpoint and print its config and size");
    std::string info_path;
    info->add_option("checkpoint", info_path)->required();

    auto* avg = app.add_subcommand("average", "write the mean of several policies of one architecture (weight averaging)");
    std::vector<std::string> avg_paths;
    std::string avg_out;
    avg->add_option("checkpoints", avg_paths, "two or more checkpoints")->required()->check(CLI::ExistingFile);
    avg->add_option("--out", avg_out, "checkpoint to write")->required();

    LIT_CLI_PARSE(app, argc, argv);
    try {
        if (*init) {
            nlohmann::json j = lit::to_json(lit::config_from_yaml_file(config_path));
            for (const auto& kv : overrides) {
                const auto eq = kv.find('=');
                if (eq == std::string::npos) throw lit::Error("--set expects key=value, got '" + kv + "'");
                const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
                j[key] = j.contains(key) && j[key].is_number() ? nlohmann::json(std::stoi(value)) : nlohmann::json(value);
            }
            lit::write_random_checkpoint(out_path, lit::config_from_json(j), read_lines(vocab_path), seed);
            std::cout << "wrote " << out_path << "\n";
        } else if (*avg) {
            average(avg_paths, avg_out);
            std::cout << "wrote " << avg_out << ", the mean of " << avg_paths.size() << " policies\n";
        } else {
            auto policy = lit::Policy::load(info_path);
            size_t params = 0;
            for (const auto& [name, t] : policy->checkpoint().tensors()) params += t.numel;
            // every metadata key as it is (variant, stage, step, seed...), the big JSON ones parsed
            nlohmann::json metadata = nlohmann::json::object();
            for (const auto& [k, v] : policy->checkpoint().metadata())
                if (k != "config" && k != "vocabulary") metadata[k] = nlohmann::json::accept(v) ? nlohmann::json::parse(v) : nlohmann::json(v);
            std::cout << nlohmann::json{{"config", lit::to_json(policy->config())},
                                        {"metadata", metadata},
                                        {"vocabulary", policy->vocabulary()},
                                        {"vocabulary_size", policy->vocabulary().size()},
                                        {"tensors", policy->checkpoint().tensors().size()},
                                        {"parameters", params},
                                        {"file_bytes", policy->checkpoint().file_size()},
                                        {"gflop_per_request_16_tokens", policy->flops_per_request(16) * 1e-9}}
                             .dump(2)
                      << "\n";
        }
    } catch (const std::exception& e) {
        std::cerr << "lit-ckpt: " << e.what() << "\n";
        return 1;
    }
    return 0;
}
