#include "dataset.h"

#include "eval.h"

#include "expert.h"

#include "h5_write.h"

#include <H5Cpp.h>

#include <cmath>
#include <cstring>
#include <optional>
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

namespace {

// the movable object nearest the grip point in the table plane: the one a closing gripper is about to take
const Object* object_under_gripper(const Env& env, const Task& task) {
    const auto grip = env.observe_state().ee_pos;
    const Object* best = nullptr;
    double best_d = 1e9;
    for (const auto& o : task.objects) {
        if (!o.movable()) continue;
        const Pose p = env.object_pose(o.name);
        const double d = std::hypot(p.pos[0] - grip[0], p.pos[1] - grip[1]);
        if (d < best_d) best = &o, best_d = d;
    }
    return best;
}

// moves it 3-4 cm sideways, onto free table (8 cm from every other object's centre), if such a spot is found
void slip(Env& env, const Task& task, const Object& obj, Rng& rng) {
    const Pose p = env.object_pose(obj.name);
    for (int attempt = 0; attempt < 8; ++attempt) {
        const double angle = rng.uniform(0, 2 * M_PI), r = rng.uniform(0.03, 0.04);
        const Vec3 to = {p.pos[0] + r * std::cos(angle), p.pos[1] + r * std::sin(angle), obj.half_height()};
        bool free = std::abs(to[0]) < 0.25 && std::abs(to[1]) < 0.25;
        for (const auto& other : task.objects) {
            if (other.name == obj.name) continue;
            const Pose q = env.object_pose(other.name);
            free = free && std::hypot(q.pos[0] - to[0], q.pos[1] - to[1]) > 0.08;
        }
        if (!free) continue;
        env.place_object(obj.name, to);
        return;
    }
}

// the driver plans until the drawn step, the expert from then on (Takeover)
class TakeoverPlanner : public Planner {
public:
    TakeoverPlanner(ExpertPlanner& expert, const Takeover& t, uint64_t seed)
        : expert_(expert), driver_(*t.driver), t_(t), draws_(seed ^ 0x7a4e0fe5ull) {}
    void reset(const Episode& ep) override {
        expert_.reset(ep);
        driver_.reset(ep);
        const int chunks = int(t_.horizon * ep.task->max_steps) / t_.exec;
        switch_at_ = t_.exec * draws_.below(chunks + 1);
        steps_ = 0;
        expert_on_ = false;
    }
    std::vector<Action> plan(const Obs& obs, const std::string& instruction) override {
        if (!expert_on_ && steps_ >= switch_at_) expert_.take_over(), expert_on_ = true;
        if (expert_on_) return expert_.plan(obs, instruction);
        std::vector<Action> chunk = driver_.plan(obs, instruction);
        chunk.resize(std::min<size_t>(chunk.size(), size_t(t_.exec)));
        steps_ += int(chunk.size());
        return chunk;
    }
    bool expert_on() const { return expert_on_; }

private:
    ExpertPlanner& expert_;
    Planner& driver_;
    const Takeover& t_;
    Rng draws_;
    int switch_at_ = 0, steps_ = 0;
    bool expert_on_ = false;
};

}  // namespace

int collect_demos(Env& env, const Task& task, int demos, uint64_t seed, DatasetWriter& writer, double slip_prob,
                  const Takeover* takeover) {
    ExpertPlanner expert(env, seed);
    std::optional<TakeoverPlanner> mixed;
    if (takeover) mixed.emplace(expert, *takeover, seed);
    Planner& planner = mixed ? static_cast<Planner&>(*mixed) : expert;
    const int n_exec = mixed ? takeover->exec : 1;
    Rng slips(seed ^ 0x5eed51195ull);
    Demo d;
    float last_grip = -1;
    auto record = [&](const Obs& o, const Action& a) {
        if (mixed && !mixed->expert_on()) return;  // the driver's own steps are not demonstrations
        d.obs.push_back(o);
        d.actions.push_back(a);
        d.states.push_back(env.full_state());
        d.robot_states.push_back(env.robot_state());
        // the gripper starts closing: now and then the object slips away, so the expert misses and tries again
        if (a[6] > 0 && last_grip < 0 && slips.uniform() < slip_prob)
            if (const Object* obj = object_under_gripper(env, task)) slip(env, task, *obj, slips);
        last_grip = a[6];
    };
    const size_t min_steps = mixed ? size_t(takeover->min_steps) : 1;
    int attempt = 0;
    for (int kept = 0; kept < demos && attempt < 3 * demos; ++attempt) {
        d.clear();
        last_grip = -1;
        const Episode ep = make_episode(task, seed * 1000003ull + uint64_t(attempt));
        if (!run_episode(env, ep, planner, n_exec, record).success || d.obs.size() < min_steps) continue;
        writer.add(d);
        ++kept;
    }
    return attempt;
}

}  // namespace lit::sim
