// lit-ckpt: write a randomly initialised checkpoint for a config, or describe a checkpoint.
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
