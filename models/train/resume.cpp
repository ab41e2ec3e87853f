// resume.cpp - the resume state's files.
#include "resume.h"

#include "lit/error.h"

#include <nlohmann/json.hpp>

#include <fstream>

namespace lit::train {

namespace fs = std::filesystem;
using nlohmann::json;

ResumePoint read_resume_point(const fs::path& dir, const std::string& variant) {
    if (!fs::exists(dir / "state.json"))
        throw Error(dir.parent_path().string() + ": nothing to resume (no resume/state.json)");
    const json st = json::parse(std::ifstream(dir / "state.json"));
    if (st.at("variant") != variant)
        throw Error("resume: the run in " + dir.parent_path().string() + " trains variant " + st.at("variant").dump());
    return {st.at("stage").get<int>(), st.at("stage_step").get<int64_t>(), st.at("step").get<int64_t>()};
}

void write_resume_point(const fs::path& dir, const std::string& variant, const ResumePoint& p) {
    fs::create_directories(dir);
    const json st{{"variant", variant}, {"stage", p.stage}, {"stage_step", p.stage_step}, {"step", p.step}};
    std::ofstream(dir / "state.json.tmp") << st.dump(2);
    fs::rename(dir / "state.json.tmp", dir / "state.json");
}

fs::path resume_model_path(const fs::path& dir) { return dir / "model.safetensors"; }

void save_optimizer(const fs::path& dir, torch::optim::Optimizer& optimizer) {
    fs::create_directories(dir);
    torch::save(optimizer, (dir / "optimizer.pt.tmp").string());
    fs::rename(dir / "optimizer.pt.tmp", dir / "optimizer.pt");
}

void load_optimizer(const fs::path& dir, torch::optim::Optimizer& optimizer) {
    torch::load(optimizer, (dir / "optimizer.pt").string());
}

}  // namespace lit::train
