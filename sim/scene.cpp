#include "scene.h"

#include <cmath>
#include <sstream>

namespace lit::sim {

namespace {

constexpr double cyl_half_height = 0.025, bowl_wall = 0.04, disc_half = 0.004;

std::string v3(const Vec3& v) {
    std::ostringstream o;
    o << v[0] << ' ' << v[1] << ' ' << v[2];
    return o.str();
}
std::string v3(const std::array<float, 3>& v) { return v3(Vec3{v[0], v[1], v[2]}); }

Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 normalized(const Vec3& a) {
    double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    return {a[0] / n, a[1] / n, a[2] / n};
}

void texture(std::ostream& o, const std::string& name, const std::string& type, const Texture& t) {
    o << "<texture name='" << name << "' type='" << type << "' builtin='" << t.builtin << "' rgb1='" << v3(t.rgb1)
      << "' rgb2='" << v3(t.rgb2) << "' markrgb='" << v3(t.rgb2) << "' mark='" << (t.marks > 0 ? "random" : "none")
      << "' random='" << t.marks << "' width='256' height='256'/>\n";
}

// a flat disc: drawn as a cylinder, collided as two crossed boxes (group 3, not drawn): MuJoCo 2.2's convex
// collider gives one contact on a flat cylinder, so objects set down on it tip or sink
void disc(std::ostream& o, const Object& b, const std::string& mat) {
    double z = disc_half - b.half_height(), h = 0.93 * b.size;
    o << "<geom type='cylinder' size='" << b.size << ' ' << disc_half << "' pos='0 0 " << z << "' " << mat
      << " contype='0' conaffinity='0'/>\n";
    for (double a : {0.0, M_PI / 4})
        o << "<geom type='box' size='" << h << ' ' << h << ' ' << disc_half << "' pos='0 0 " << z << "' euler='0 0 " << a
          << "' group='3'/>\n";
}

void object_body(std::ostream& o, const Object& b) {
    std::string mat = b.checker ? "material='mat_" + b.name + "'" : "rgba='" + v3(b.rgb) + " 1'";
    o << "<body name='" << b.name << "' pos='" << b.x << ' ' << b.y << ' ' << b.half_height() << "' euler='0 0 "
      << b.yaw << "'>\n";
    switch (b.shape) {
    case Shape::cube:
        o << "<freejoint/><geom type='box' size='" << b.size << ' ' << b.size << ' ' << b.size << "' " << mat
          << " mass='0.05' condim='4' friction='1.5 0.02 0.0001'/>\n";
        break;
    case Shape::cylinder:
        // drawn as a cylinder, collided as two crossed boxes: MuJoCo 2.2 finds one contact between a cylinder and a
        // box, so a cylinder set down on a plate would tip over
        o << "<freejoint/><geom type='cylinder' size='" << b.size << ' ' << cyl_half_height << "' " << mat
          << " mass='0.05' contype='0' conaffinity='0'/>\n";
        for (double a : {0.0, M_PI / 4})
            o << "<geom type='box' size='" << 0.9 * b.size << ' ' << 0.9 * b.size << ' ' << cyl_half_height << "' euler='0 0 "
              << a << "' mass='0' group='3' condim='4' friction='1.5 0.02 0.0001'/>\n";
        break;
    case Shape::plate: disc(o, b, mat); break;
    case Shape::bowl: {
        // a flat bottom and a ring of thin wall segments (MuJoCo 2.2 collides concave meshes as their hull)
        disc(o, b, mat);
        const int n = 16;
        double half_len = b.size * std::tan(M_PI / n) + 0.002;
        for (int i = 0; i < n; ++i) {
            double a = 2 * M_PI * i / n, r = b.size - 0.003;
            o << "<geom type='box' size='0.003 " << half_len << ' ' << bowl_wall / 2 << "' pos='" << r * std::cos(a) << ' '
              << r * std::sin(a) << ' ' << bowl_wall / 2 - b.half_height() << "' euler='0 0 " << a << "' " << mat << "/>\n";
        }
        break;
    }
    }
    o << "</body>\n";
}

}  // namespace

double Object::half_height() const {
    switch (shape) {
    case Shape::cube: return size;
    case Shape::cylinder: return cyl_half_height;
    case Shape::plate: return disc_half;
    case Shape::bowl: return bowl_wall / 2;
    }
    return 0;
}

double Object::support_top() const {
    switch (shape) {
    case Shape::cube: return 2 * size;
    case Shape::cylinder: return 2 * cyl_half_height;
    case Shape::plate:
    case Shape::bowl: return 2 * disc_half;
    }
    return 0;
}

double Object::xy_tolerance() const {
    switch (shape) {
    case Shape::cube:
    case Shape::cylinder: return 0.8 * size;
    case Shape::plate: return size - 0.01;
    case Shape::bowl: return size - 0.02;
    }
    return 0;
}

void camera_pose(const Camera& c, Vec3& pos, Vec3& xaxis, Vec3& yaxis) {
    double az = c.azimuth * M_PI / 180, el = c.elevation * M_PI / 180;
    pos = {c.lookat[0] + c.distance * std::cos(el) * std::cos(az), c.lookat[1] + c.distance * std::cos(el) * std::sin(az),
           c.lookat[2] + c.distance * std::sin(el)};
    Vec3 f = normalized({c.lookat[0] - pos[0], c.lookat[1] - pos[1], c.lookat[2] - pos[2]});
    double yaw = c.yaw * M_PI / 180, pitch = c.pitch * M_PI / 180;
    f = {f[0] * std::cos(yaw) - f[1] * std::sin(yaw), f[0] * std::sin(yaw) + f[1] * std::cos(yaw), f[2]};
    xaxis = normalized(cross(f, {0, 0, 1}));
    yaxis = cross(xaxis, f);
    f = normalized({f[0] * std::cos(pitch) + yaxis[0] * std::sin(pitch), f[1] * std::cos(pitch) + yaxis[1] * std::sin(pitch),
                    f[2] * std::cos(pitch) + yaxis[2] * std::sin(pitch)});
    xaxis = normalized(cross(f, {0, 0, 1}));
    yaxis = cross(xaxis, f);
}

std::array<double, 2> project_to_image(const Camera& c, const Vec3& p) {
    Vec3 pos, x, y;
    camera_pose(c, pos, x, y);
    const Vec3 back = cross(x, y);  // MuJoCo cameras look along -z
    const Vec3 d = {p[0] - pos[0], p[1] - pos[1], p[2] - pos[2]};
    auto dot = [&](const Vec3& a) { return d[0] * a[0] + d[1] * a[1] + d[2] * a[2]; };
    const double depth = -dot(back);
    if (depth <= 0) return {-1, -1};
    const double f = 0.5 / std::tan(c.fovy * M_PI / 360);  // focal length in image sides
    return {0.5 + f * dot(x) / depth, 0.5 - f * dot(y) / depth};
}

std::string to_mjcf(const Scene& s) {
    std::ostringstream o;
    o << "<mujoco model='lit_tabletop'>\n<compiler autolimits='true' angle='radian'/>\n"
      << "<option timestep='0.002' cone='elliptic' impratio='10'/>\n"
      << "<visual><global offwidth='" << s.image_size << "' offheight='" << s.image_size << "'/>"
      << "<quality shadowsize='256'/><map znear='0.01'/>"
      << "<headlight ambient='" << s.light.ambient << ' ' << s.light.ambient << ' ' << s.light.ambient
      << "' diffuse='0.15 0.15 0.15' specular='0 0 0'/></visual>\n<asset>\n";
    texture(o, "tex_table", "2d", s.table);
    texture(o, "tex_wall", "2d", s.wall);
    o << "<material name='mat_table' texture='tex_table' texrepeat='3 3' texuniform='true'/>\n"
      << "<material name='mat_wall' texture='tex_wall' texrepeat='1 1'/>\n";
    for (const auto& b : s.objects)
        if (b.checker) {
            std::array<float, 3> dark = {b.rgb[0] * 0.4f, b.rgb[1] * 0.4f, b.rgb[2] * 0.4f};
            texture(o, "tex_" + b.name, "cube", {"checker", b.rgb, dark, 0.0f});
            o << "<material name='mat_" << b.name << "' texture='tex_" << b.name << "'/>\n";
        }
    Vec3 cpos, cx, cy;
    camera_pose(s.agentview, cpos, cx, cy);
    o << "</asset>\n<worldbody>\n"
      << "<light directional='true' pos='0 0 1.5' dir='" << v3(s.light.dir) << "' diffuse='" << v3(s.light.diffuse)
      << "' specular='0.1 0.1 0.1' castshadow='" << (s.light.shadows ? "true" : "false") << "'/>\n"
      << "<geom name='floor' type='plane' size='3 3 0.1' pos='0 0 -0.75' rgba='0.3 0.3 0.32 1' contype='0' conaffinity='0'/>\n"
      << "<geom name='table' type='plane' size='" << table_half_x << ' ' << table_half_y
      << " 0.05' material='mat_table' condim='4' friction='1 0.005 0.0001'/>\n"
      << "<geom name='table_edge' type='box' size='" << table_half_x << ' ' << table_half_y
      << " 0.025' pos='0 0 -0.026' material='mat_table' contype='0' conaffinity='0'/>\n"
      << "<geom name='wall' type='plane' size='1.5 1.2 0.1' pos='" << wall_x << " 0 0.3' zaxis='1 0 0' material='mat_wall'/>\n"
      << "<camera name='agentview' pos='" << v3(cpos) << "' xyaxes='" << v3(cx) << ' ' << v3(cy) << "' fovy='"
      << s.agentview.fovy << "'/>\n";
    // the gripper: a free palm welded to a mocap target, two slide-joint fingers opening along the palm's y
    std::string quat = std::to_string(std::cos(s.ee_yaw_start / 2)) + " 0 0 " + std::to_string(std::sin(s.ee_yaw_start / 2));
    o << "<body name='target' mocap='true' pos='" << v3(s.ee_start) << "' quat='" << quat << "'/>\n"
      << "<body name='palm' pos='" << v3(s.ee_start) << "' quat='" << quat << "'>\n<freejoint name='palm_free'/>\n"
      << "<site name='grip' size='0.005' rgba='1 0 0 0'/>\n"
      << "<geom type='box' size='0.02 0.055 0.015' pos='0 0 0.065' rgba='0.25 0.25 0.28 1' mass='0.3'/>\n"
      << "<geom type='cylinder' size='0.025 0.04' pos='0 0 0.12' rgba='0.7 0.7 0.72 1' mass='0.1'/>\n"
      << "<camera name='wrist' pos='0.05 0 0.07' xyaxes='0 -1 0 0.95 0 -0.3' fovy='75'/>\n";
    for (int side : {1, -1})
        o << "<body name='finger_" << (side > 0 ? 'l' : 'r') << "' pos='0 " << side * 0.045 << " 0'>\n"
          << "<joint name='finger_" << (side > 0 ? 'l' : 'r') << "' type='slide' axis='0 " << -side
          << " 0' range='0 0.04' damping='5'/>\n"
          << "<geom type='box' size='0.012 0.006 0.03' pos='0 0 0.02' rgba='0.15 0.15 0.15 1' mass='0.02' condim='4' "
             "friction='1.5 0.02 0.0001'/>\n</body>\n";
    o << "</body>\n";
    for (const auto& b : s.objects) object_body(o, b);
    o << "</worldbody>\n<equality><weld body1='target' body2='palm' solref='0.01 1'/></equality>\n"
      << "<actuator><position joint='finger_l' kp='300' ctrlrange='0 0.04'/>"
      << "<position joint='finger_r' kp='300' ctrlrange='0 0.04'/></actuator>\n</mujoco>\n";
    return o.str();
}

}  // namespace lit::sim
