// collect.cpp - demonstrations from the scripted expert, with slips and policy takeovers (collect.h).
#include "collect.h"

#include "eval.h"
#include "expert.h"

#include <cmath>
#include <optional>

namespace lit::sim {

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
