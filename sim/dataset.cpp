#include "dataset.h"

#include "h5_write.h"

#include <H5Cpp.h>

#include <cstring>
#include <stdexcept>

namespace lit::sim {

namespace {

using h5::attr;
using h5::write;

template <class Row, class F> std::vector<float> rows(const std::vector<Row>& v, size_t width, F get) {
    std::vector<float> out;
    out.reserve(v.size() * width);
    for (const auto& r : v) {
        auto x = get(r);
        out.insert(out.end(), x.begin(), x.begin() + width);
    }
    return out;
}

}  // namespace

struct DatasetWriter::File {
    H5::H5File file;
    H5::Group data;
    explicit File(const std::string& path) : file(path, H5F_ACC_TRUNC), data(file.createGroup("data")) {}
};

DatasetWriter::DatasetWriter(const std::string& path, const Task& task, const nlohmann::json& env_args)
    : task_(task), env_args_(env_args) {
    H5::Exception::dontPrint();
    try {
        f_ = std::make_unique<File>(path);
    } catch (const H5::Exception& e) {
        throw std::runtime_error("HDF5: cannot create " + path + ": " + e.getDetailMsg());
    }
}

DatasetWriter::~DatasetWriter() {
    if (f_) close();
}

void DatasetWriter::add(const Demo& d) {
    const hsize_t T = d.obs.size(), S = hsize_t(d.obs.at(0).size);
    if (d.actions.size() != T || d.states.size() != T || d.robot_states.size() != T)
        throw std::runtime_error("demo arrays differ in length");
    H5::Group demo = f_->data.createGroup("demo_" + std::to_string(n_demos_));
    H5::Group obs = demo.createGroup("obs");
    std::vector<uint8_t> agent, wrist;
    agent.reserve(T * S * S * 3), wrist.reserve(T * S * S * 3);
    for (const auto& o : d.obs) {
        agent.insert(agent.end(), o.agentview.begin(), o.agentview.end());
        wrist.insert(wrist.end(), o.wrist.begin(), o.wrist.end());
    }
    write(obs, "agentview_rgb", {T, S, S, 3}, agent);
    write(obs, "eye_in_hand_rgb", {T, S, S, 3}, wrist);
    write(obs, "ee_pos", {T, 3}, rows(d.obs, 3, [](const Obs& o) { return o.ee_pos; }));
    write(obs, "ee_ori", {T, 3}, rows(d.obs, 3, [](const Obs& o) { return o.ee_ori; }));
    write(obs, "ee_states", {T, 6}, rows(d.obs, 6, [](const Obs& o) { return o.state(); }));
    write(obs, "gripper_states", {T, 2}, rows(d.obs, 2, [](const Obs& o) { return o.gripper; }));
    write(obs, "joint_states", {T, 7}, rows(d.obs, 7, [](const Obs& o) { return o.joints; }));
    write(demo, "actions", {T, 7}, rows(d.actions, 7, [](const Action& a) { return a; }));
    const hsize_t n_state = d.states[0].size();
    write(demo, "states", {T, n_state}, rows(d.states, n_state, [](const std::vector<float>& s) { return s; }));
    write(demo, "robot_states", {T, 9}, rows(d.robot_states, 9, [](const std::array<float, 9>& s) { return s; }));
    std::vector<uint8_t> rewards(T, 0), dones(T, 0);
    rewards.back() = dones.back() = 1;  // only successful demonstrations are kept: the last step succeeds
    write(demo, "rewards", {T}, rewards);
    write(demo, "dones", {T}, dones);
    attr(demo, "num_samples", long(T));
    ++n_demos_;
    total_ += long(T);
}

void DatasetWriter::close() {
    nlohmann::json problem = {{"problem_name", task_.suite}, {"task_name", task_.name},
                              {"language_instruction", task_.instruction}};
    attr(f_->data, "problem_info", problem.dump());
    attr(f_->data, "env_args", env_args_.dump());
    attr(f_->data, "bddl_file_name", "lit-sim:" + task_.name);
    attr(f_->data, "image_convention", "upright: row 0 is the top of the image (LIBERO stores OpenGL order, upside-down)");
    attr(f_->data, "num_demos", long(n_demos_));
    attr(f_->data, "total", total_);
    f_->data.close();
    f_->file.close();
    f_.reset();
}

}  // namespace lit::sim
