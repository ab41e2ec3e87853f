// perturb.h - LIBERO-Plus's seven perturbation dimensions, each with difficulty levels 1-5.
//
// Every dimension is one Perturbation: sample() draws an instance's parameters from (level, rng) as plain
// JSON (what the manifest lists), apply() edits an Episode with them. Same seed, same instance.
//
//   auto m = make_manifest(suite_tasks("all"), /*per_level=*/1, /*seed=*/0);
//   Episode ep = instantiate(m[0]);
#pragma once

#include "tasks.h"

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace lit::sim {

class Perturbation {
public:
    virtual ~Perturbation() = default;
    virtual std::string name() const = 0;
    virtual nlohmann::json sample(int level, Rng& rng) const = 0;
    virtual void apply(const nlohmann::json& params, Episode& ep) const = 0;
};

// camera, robot_init, language, lighting, background, sensor_noise, layout
const std::vector<std::unique_ptr<Perturbation>>& perturbations();
const Perturbation& perturbation(const std::string& name);

struct Instance {
    std::string id, dimension, task;
    int level = 0;
    uint64_t seed = 0;  // the episode's layout seed
    nlohmann::json params;
};

// every dimension x level 1-5 x task x per_level instances, all drawn from `seed`.
std::vector<Instance> make_manifest(const std::vector<const Task*>& tasks, int per_level, uint64_t seed);
nlohmann::json manifest_to_json(const std::vector<Instance>& instances, uint64_t seed);
std::vector<Instance> manifest_from_json(const nlohmann::json& j);
Episode instantiate(const Instance& inst);

// corrupts an RGB image (size*size*3) in place: motion, gaussian, zoom, fog or glass blur.
void corrupt(const SensorNoise& noise, std::vector<uint8_t>& rgb, int size);

}  // namespace lit::sim
