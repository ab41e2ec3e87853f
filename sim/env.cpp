#include "env.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>
#include <stdexcept>

namespace lit::sim {

namespace {

// substeps of 2 ms per 50 ms control step; settle time lets objects come to rest after a load.
constexpr int substeps = 25, settle_steps = 150;
// the mocap target may lead the palm by this much, so pushing against the table does not wind up.
constexpr double max_lead = 0.05;
constexpr double ws_lo[3] = {-0.35, -0.35, 0.012}, ws_hi[3] = {0.3, 0.35, 0.4};

EGLDisplay egl_display() {
    static EGLDisplay display = EGL_NO_DISPLAY;
    static std::once_flag once;
    std::call_once(once, [] {
        auto get_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
        if (!get_display) return;
        display = get_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
        if (display != EGL_NO_DISPLAY && !eglInitialize(display, nullptr, nullptr)) display = EGL_NO_DISPLAY;
    });
    if (display == EGL_NO_DISPLAY) throw std::runtime_error("EGL: no surfaceless Mesa display (libegl-mesa0 installed?)");
    return display;
}

}  // namespace

struct Env::Renderer {
    EGLDisplay display;
    EGLContext context = EGL_NO_CONTEXT;
    mjvScene scn;
    mjvOption opt;
    mjvCamera cam;
    mjrContext con;
    bool made = false;

    Renderer() : display(egl_display()) {
        const EGLint attribs[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_RED_SIZE, 8,
                                  EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8, EGL_DEPTH_SIZE, 24, EGL_NONE};
        EGLConfig config;
        EGLint n = 0;
        if (!eglChooseConfig(display, attribs, &config, 1, &n) || n < 1) throw std::runtime_error("EGL: no config");
        eglBindAPI(EGL_OPENGL_API);
        context = eglCreateContext(display, config, EGL_NO_CONTEXT, nullptr);
        if (context == EGL_NO_CONTEXT) throw std::runtime_error("EGL: cannot create a context");
        mjv_defaultScene(&scn);
        mjv_defaultOption(&opt);
        opt.geomgroup[3] = 0;  // collision-only geoms (scene.cpp)
        mjv_defaultCamera(&cam);
        mjr_defaultContext(&con);
    }
    ~Renderer() {
        current();
        release();
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        eglDestroyContext(display, context);
    }
    void current() {
        if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context))
            throw std::runtime_error("EGL: cannot make the context current");
    }
    void release() {
        if (!made) return;
        mjr_freeContext(&con);
        mjv_freeScene(&scn);
        made = false;
    }
    void load(const mjModel* m) {
        current();
        release();
        mjv_makeScene(m, &scn, 2000);
        mjr_makeContext(m, &con, mjFONTSCALE_50);
        mjr_setBuffer(mjFB_OFFSCREEN, &con);
        made = true;
    }
};

// one Env at a time inside MuJoCo's model compiler and Mesa: `lit-sim collect --jobs 2` died once with a general
// protection fault inside swrast_dri.so (llvmpipe) while two threads rendered into their own EGL contexts, and
// TSan reports races inside Mesa between such threads (tests/tsan.supp). Physics, the expert and the policy
// still run in parallel; only compiling, GL setup and rendering take turns (docs/sim.md, "Threads").
static std::mutex& library_mutex() {
    static std::mutex m;
    return m;
}

std::array<float, 8> Obs::state() const {
    return {ee_pos[0], ee_pos[1], ee_pos[2], ee_ori[0], ee_ori[1], ee_ori[2], gripper[0], gripper[1]};
}

std::array<float, 3> quat_to_axis_angle(const double* q) {
    double s = q[0] < 0 ? -1 : 1;  // q and -q are the same rotation; take the short way
    double w = s * q[0], v[3] = {s * q[1], s * q[2], s * q[3]};
    double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (n < 1e-12) return {0, 0, 0};
    double angle = 2 * std::atan2(n, w);
    return {float(v[0] / n * angle), float(v[1] / n * angle), float(v[2] / n * angle)};
}

Env::Env(int image_size) : image_size_(image_size) {
    std::lock_guard serial(library_mutex());  // EGL context creation, like model loading, one at a time
    if (image_size > 0) r_ = std::make_unique<Renderer>();
}

Env::~Env() {
    {
        std::lock_guard serial(library_mutex());
        r_.reset();
    }
    if (d_) mj_deleteData(d_);
    if (m_) mj_deleteModel(m_);
}

void Env::load(const Scene& scene) {
    Scene s = scene;
    s.image_size = std::max(image_size_, 1);
    std::string xml = to_mjcf(s);
    auto vfs = std::make_unique<mjVFS>();
    mj_defaultVFS(vfs.get());
    mj_makeEmptyFileVFS(vfs.get(), "scene.xml", int(xml.size()));
    std::memcpy(vfs->filedata[mj_findFileVFS(vfs.get(), "scene.xml")], xml.data(), xml.size());
    char err[1000] = "";
    // MuJoCo 2.2 does not document its XML parser and compiler as reentrant: one Env at a time
    std::lock_guard serial(library_mutex());
    mjModel* m = mj_loadXML("scene.xml", vfs.get(), err, sizeof err);
    mj_deleteVFS(vfs.get());
    if (!m) throw std::runtime_error(std::string("MuJoCo: ") + err);
    if (d_) mj_deleteData(d_);
    if (m_) mj_deleteModel(m_);
    m_ = m;
    d_ = mj_makeData(m_);
    palm_ = mj_name2id(m_, mjOBJ_BODY, "palm");
    mocap_ = m_->body_mocapid[mj_name2id(m_, mjOBJ_BODY, "target")];
    grip_site_ = mj_name2id(m_, mjOBJ_SITE, "grip");
    mj_forward(m_, d_);
    for (int i = 0; i < settle_steps; ++i) mj_step(m_, d_);
    if (r_) r_->load(m_);
}

void Env::step(const Action& a) {
    auto clip = [](float v) { return std::clamp(double(v), -1.0, 1.0); };
    double* mp = d_->mocap_pos + 3 * mocap_;
    const double* palm = d_->xpos + 3 * palm_;
    for (int i = 0; i < 3; ++i) {
        double t = mp[i] + clip(a[i]) * max_delta_pos;
        t = std::clamp(t, palm[i] - max_lead, palm[i] + max_lead);
        mp[i] = std::clamp(t, ws_lo[i], ws_hi[i]);
    }
    double rot[3] = {clip(a[3]) * max_delta_rot, clip(a[4]) * max_delta_rot, clip(a[5]) * max_delta_rot};
    double angle = mju_norm3(rot);
    if (angle > 1e-9) {
        double axis[3] = {rot[0] / angle, rot[1] / angle, rot[2] / angle}, dq[4], q[4];
        mju_axisAngle2Quat(dq, axis, angle);
        double* mq = d_->mocap_quat + 4 * mocap_;
        mju_mulQuat(q, dq, mq);  // world-frame delta, as LIBERO's OSC
        mju_normalize4(q);
        mju_copy4(mq, q);
    }
    double g = (clip(a[6]) + 1) / 2 * 0.04;
    d_->ctrl[0] = d_->ctrl[1] = g;
    for (int i = 0; i < substeps; ++i) mj_step(m_, d_);
}

Obs Env::observe_state() const {
    Obs o;
    o.size = image_size_;
    const double* p = d_->site_xpos + 3 * grip_site_;
    o.ee_pos = {float(p[0]), float(p[1]), float(p[2])};
    o.ee_ori = quat_to_axis_angle(d_->xquat + 4 * palm_);
    for (int i = 0; i < 2; ++i) {
        int j = mj_name2id(m_, mjOBJ_JOINT, i == 0 ? "finger_l" : "finger_r");
        o.gripper[i] = float(d_->qpos[m_->jnt_qposadr[j]]);
    }
    int free = m_->jnt_qposadr[m_->body_jntadr[palm_]];
    for (int i = 0; i < 7; ++i) o.joints[i] = float(d_->qpos[free + i]);
    return o;
}

Obs Env::observe() {
    Obs o = observe_state();
    if (!r_) return o;
    render(mj_name2id(m_, mjOBJ_CAMERA, "agentview"), o.agentview);
    render(mj_name2id(m_, mjOBJ_CAMERA, "wrist"), o.wrist);
    return o;
}

void Env::render(int camera, std::vector<uint8_t>& out) {
    std::lock_guard serial(library_mutex());
    r_->current();
    r_->cam.type = mjCAMERA_FIXED;
    r_->cam.fixedcamid = camera;
    mjrRect viewport = {0, 0, image_size_, image_size_};
    mjv_updateScene(m_, d_, &r_->opt, nullptr, &r_->cam, mjCAT_ALL, &r_->scn);
    mjr_render(viewport, &r_->scn, &r_->con);
    std::vector<uint8_t> flipped(size_t(image_size_) * image_size_ * 3);
    mjr_readPixels(flipped.data(), nullptr, viewport, &r_->con);
    // OpenGL reads bottom row first; store upright (top row first)
    out.resize(flipped.size());
    size_t row = size_t(image_size_) * 3;
    for (int y = 0; y < image_size_; ++y)
        std::memcpy(out.data() + y * row, flipped.data() + (image_size_ - 1 - y) * row, row);
}

std::vector<float> Env::full_state() const {
    std::vector<float> s;
    s.reserve(m_->nq + m_->nv);
    for (int i = 0; i < m_->nq; ++i) s.push_back(float(d_->qpos[i]));
    for (int i = 0; i < m_->nv; ++i) s.push_back(float(d_->qvel[i]));
    return s;
}

std::array<float, 9> Env::robot_state() const {
    Obs o = observe_state();
    const double* q = d_->xquat + 4 * palm_;
    const double* p = d_->xpos + 3 * palm_;
    return {float(p[0]), float(p[1]), float(p[2]), float(q[0]), float(q[1]), float(q[2]), float(q[3]), o.gripper[0], o.gripper[1]};
}

Pose Env::object_pose(const std::string& name) const {
    int b = mj_name2id(m_, mjOBJ_BODY, name.c_str());
    if (b < 0) throw std::runtime_error("no object " + name);
    const double* p = d_->xpos + 3 * b;
    const double* q = d_->xquat + 4 * b;
    double yaw = std::atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
    return {{p[0], p[1], p[2]}, yaw};
}

double Env::object_speed(const std::string& name) const {
    int b = mj_name2id(m_, mjOBJ_BODY, name.c_str());
    if (b < 0 || m_->body_jntnum[b] == 0) return 0;
    const double* v = d_->qvel + m_->jnt_dofadr[m_->body_jntadr[b]];
    return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

bool Env::touches_gripper(const std::string& name) const {
    int b = mj_name2id(m_, mjOBJ_BODY, name.c_str());
    for (int i = 0; i < d_->ncon; ++i) {
        int b1 = m_->geom_bodyid[d_->contact[i].geom1], b2 = m_->geom_bodyid[d_->contact[i].geom2];
        int other = b1 == b ? b2 : b2 == b ? b1 : -1;
        if (other >= 0 && m_->body_rootid[other] == palm_) return true;
    }
    return false;
}

void Env::place_object(const std::string& name, const Vec3& pos, const Vec3& vel) {
    const int b = mj_name2id(m_, mjOBJ_BODY, name.c_str());
    if (b < 0 || m_->body_jntnum[b] == 0) throw std::runtime_error("no free object " + name);
    const int j = m_->body_jntadr[b];
    double* q = d_->qpos + m_->jnt_qposadr[j];
    double* v = d_->qvel + m_->jnt_dofadr[j];
    for (int i = 0; i < 3; ++i) q[i] = pos[i], v[i] = vel[i], v[3 + i] = 0;
    q[3] = 1, q[4] = q[5] = q[6] = 0;
    mj_forward(m_, d_);
}

void Env::place_gripper(const Vec3& grip) {
    // the grip site sits at the palm's origin
    const int j = m_->body_jntadr[palm_];
    double* q = d_->qpos + m_->jnt_qposadr[j];
    double* mp = d_->mocap_pos + 3 * mocap_;
    double* mq = d_->mocap_quat + 4 * mocap_;
    for (int i = 0; i < 3; ++i) q[i] = mp[i] = grip[i];
    q[3] = mq[0] = 1, q[4] = q[5] = q[6] = mq[1] = mq[2] = mq[3] = 0;
    for (int i = 0; i < 6; ++i) d_->qvel[m_->jnt_dofadr[j] + i] = 0;
    mj_forward(m_, d_);
}

}  // namespace lit::sim
