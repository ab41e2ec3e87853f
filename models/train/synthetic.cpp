// synthetic.cpp - writes data/demo_i/{actions, obs/...} and the problem_info attribute like LIBERO's scripts.
#include "synthetic.h"

#include "lit/noise.h"

#include <H5Cpp.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

namespace lit::train {

namespace {

template <typename T>
void write(H5::Group& g, const std::string& name, const std::vector<hsize_t>& dims, const std::vector<T>& v,
           const H5::PredType& file_type, const H5::PredType& mem_type) {
    H5::DataSpace space(int(dims.size()), dims.data());
    H5::DataSet ds = g.createDataSet(name, file_type, space);
    if (!v.empty()) ds.write(v.data(), mem_type);
}

}  // namespace

void write_synthetic_libero(const std::string& path, const SyntheticSpec& spec) {
    H5::Exception::dontPrint();
    auto omitted = [&](const std::string& key) { return std::find(spec.omit.begin(), spec.omit.end(), key) != spec.omit.end(); };
    H5::H5File f(path, H5F_ACC_TRUNC);
    H5::Group data = f.createGroup("data");
    if (!omitted("problem_info")) {
        const std::string info =
            nlohmann::json{{"problem_name", "synthetic_reach"}, {"language_instruction", spec.instruction}}.dump();
        H5::StrType vl(H5::PredType::C_S1, H5T_VARIABLE);
        data.createAttribute("problem_info", vl, H5::DataSpace(H5S_SCALAR)).write(vl, info);
    }
    std::vector<float> rnd(16);
    const int s = spec.image_size;
    for (int i = 0; i < spec.demos; ++i) {
        H5::Group demo = data.createGroup("demo_" + std::to_string(i));
        H5::Group obs = demo.createGroup("obs");
        const int T = i == spec.empty_demo ? 0 : spec.steps;
        gaussian_noise(spec.seed * 1009 + uint64_t(i), rnd.data(), rnd.size());
        double pos[3], targets[2][3];
        for (int k = 0; k < 3; ++k) pos[k] = 0.2 * rnd[k], targets[0][k] = 0.3 * rnd[3 + k], targets[1][k] = 0.3 * rnd[6 + k];
        if (spec.two_targets) targets[0][2] = targets[1][2] = 0;  // where a target is shows in x and y only
        const double* target = targets[spec.two_targets ? spec.reach : 0];
        auto widen = [&](const std::string& key, hsize_t n) { return spec.widen == key ? n + 1 : n; };
        const hsize_t wpos = widen("obs/ee_pos", 3), wori = widen("obs/ee_ori", 3), wgrip = widen("obs/gripper_states", 2);
        const hsize_t wact = widen("actions", 7), wch = widen("obs/agentview_rgb", 3);
        std::vector<double> ee_pos, ee_ori, grip, actions;
        std::vector<uint8_t> agent(size_t(T) * s * s * wch, 20), wrist(size_t(T) * s * s * 3, 40);
        for (int t = 0; t < T; ++t) {
            const bool closing = t >= T / 2;
            for (hsize_t k = 0; k < wpos; ++k) ee_pos.push_back(k < 3 ? pos[k] : 0.0);
            for (hsize_t k = 0; k < wori; ++k) ee_ori.push_back(k < 3 ? 0.1 * std::sin(0.2 * t + k) : 0.0);
            for (hsize_t k = 0; k < wgrip; ++k) grip.push_back(closing ? 0.01 : 0.04);
            for (hsize_t k = 0; k < wact; ++k)
                actions.push_back(k < 3 ? 4.0 * (target[k] - pos[k]) : k == 6 ? (closing ? 1.0 : -1.0) : 0.0);
            // the target as a bright square: agentview sees it in the world, the wrist camera relative to the hand
            auto square = [&](std::vector<uint8_t>& img, size_t ch, double x, double y, uint8_t r, uint8_t g) {
                const int cx = std::clamp(int((x + 0.6) / 1.2 * s), 2, s - 3), cy = std::clamp(int((y + 0.6) / 1.2 * s), 2, s - 3);
                for (int yy = cy - 2; yy <= cy + 2; ++yy)
                    for (int xx = cx - 2; xx <= cx + 2; ++xx) {
                        uint8_t* px = img.data() + ((size_t(t) * s + yy) * s + xx) * ch;
                        px[0] = r, px[1] = g, px[2] = 30;
                    }
            };
            if (spec.two_targets) {
                for (int j = 0; j < 2; ++j) {
                    const uint8_t r = j == 0 ? 230 : 40, g = j == 0 ? 40 : 230;
                    square(agent, wch, targets[j][0], targets[j][1], r, g);
                    square(wrist, 3, targets[j][0] - pos[0], targets[j][1] - pos[1], r, g);
                }
            } else {
                square(agent, wch, target[0], target[1], 230, 40);
                square(wrist, 3, target[0] - pos[0], target[1] - pos[1], 40, 230);
            }
            for (int k = 0; k < 3; ++k) pos[k] += 0.15 * (target[k] - pos[k]);
        }
        if (spec.blank_images) std::fill(agent.begin(), agent.end(), 20), std::fill(wrist.begin(), wrist.end(), 40);
        const auto F64 = H5::PredType::IEEE_F64LE, D = H5::PredType::NATIVE_DOUBLE;
        const hsize_t uT = hsize_t(T), us = hsize_t(s);
        if (!omitted("actions")) write(demo, "actions", {uT, wact}, actions, F64, D);
        if (!omitted("obs/ee_pos")) write(obs, "ee_pos", {uT, wpos}, ee_pos, F64, D);
        if (!omitted("obs/ee_ori")) write(obs, "ee_ori", {uT, wori}, ee_ori, F64, D);
        if (!omitted("obs/gripper_states")) write(obs, "gripper_states", {uT, wgrip}, grip, F64, D);
        const auto U8 = H5::PredType::STD_U8LE, M8 = H5::PredType::NATIVE_UINT8;
        if (!omitted("obs/agentview_rgb")) write(obs, "agentview_rgb", {uT, us, us, wch}, agent, U8, M8);
        if (!omitted("obs/eye_in_hand_rgb")) write(obs, "eye_in_hand_rgb", {uT, us, us, 3}, wrist, U8, M8);
    }
}

}  // namespace lit::train
