// env.h - the tabletop on MuJoCo: physics, a 20 Hz end-effector controller and headless EGL rendering.
//
//   lit::sim::Env env(128);                 // one EGL context per Env; use an Env from one thread at a time
//                                            // Env(0): no cameras, state only (fast checks of tasks and experts)
//   env.load(scene);                        // compiles the scene's MJCF and lets it settle
//   lit::sim::Obs o = env.observe();        // two upright RGB images + the 8-D state
//   env.step(action);                       // LIBERO's 7-D action, one 50 ms control step
#pragma once

#include "scene.h"

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

struct mjModel_;
struct mjData_;

namespace lit::sim {

using Action = std::array<float, 7>;

// action scaling of LIBERO's OSC controller: 1.0 means 5 cm / 0.5 rad per step; gripper -1 open, +1 closed.
constexpr double max_delta_pos = 0.05, max_delta_rot = 0.5;
constexpr int control_hz = 20;
// fingers closed past this (of 0.04) may hold something: a cube or cylinder stops them near 0.02-0.025
constexpr double held_fingers = 0.01;

struct Obs {
    int size = 0;
    std::vector<uint8_t> agentview, wrist;  // size*size*3 RGB, top row first
    std::array<float, 3> ee_pos{}, ee_ori{};  // grip point; orientation as axis-angle (0 = pointing down)
    std::array<float, 2> gripper{};           // finger joint positions, 0 = open, 0.04 = closed
    std::array<float, 7> joints{};            // the palm's free joint (pos, quat wxyz): this robot has no arm
    std::array<float, 8> state() const;        // ee_pos + ee_ori + gripper (docs/model.md)
};

struct Pose {
    Vec3 pos;
    double yaw;
};

class Env {
public:
    explicit Env(int image_size);
    ~Env();
    Env(const Env&) = delete;
    Env& operator=(const Env&) = delete;

    void load(const Scene& scene);
    void step(const Action& a);
    Obs observe();                // renders both cameras (none with image size 0)
    Obs observe_state() const;    // the same without images
    std::vector<float> full_state() const;   // qpos + qvel
    std::array<float, 9> robot_state() const;  // palm pos + quat + fingers

    Pose object_pose(const std::string& name) const;
    double object_speed(const std::string& name) const;  // linear speed, m/s
    bool touches_gripper(const std::string& name) const;  // any contact with the fingers or the palm

    // scripted set-ups (tests): a free object's centre moved to `pos`, upright, moving at `vel`; the gripper's
    // grip point moved to `grip` (palm and its mocap target, yaw 0). Both update positions and contacts.
    void place_object(const std::string& name, const Vec3& pos, const Vec3& vel = {0, 0, 0});
    void place_gripper(const Vec3& grip);
    const mjModel_* model() const { return m_; }

private:
    struct Renderer;
    mjModel_* m_ = nullptr;
    mjData_* d_ = nullptr;
    std::unique_ptr<Renderer> r_;
    int image_size_;
    int palm_ = -1, mocap_ = -1, grip_site_ = -1;
    void render(int camera, std::vector<uint8_t>& out);
};

// axis-angle of a unit quaternion (w, x, y, z).
std::array<float, 3> quat_to_axis_angle(const double* q);

}  // namespace lit::sim
