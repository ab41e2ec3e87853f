// scene.h - what one episode's tabletop looks like, and its MJCF model generated in code.
//
//   lit::sim::Scene s;                       // defaults are the nominal (unperturbed) scene
//   s.objects.push_back({"red_cube", Shape::cube, {0.8f, 0.1f, 0.1f}, 0.02, 0.05, 0.1, 0.3});
//   std::string xml = lit::sim::to_mjcf(s);   // compiled by Env::load
#pragma once

#include <array>
#include <string>
#include <vector>

namespace lit::sim {

enum class Shape { cube, cylinder, bowl, plate };

using Vec3 = std::array<double, 3>;

struct Object {
    std::string name;
    Shape shape = Shape::cube;
    std::array<float, 3> rgb = {0.8f, 0.1f, 0.1f};
    double size = 0.02;  // cube half-side, cylinder radius, bowl/plate outer radius
    double x = 0, y = 0, yaw = 0;
    bool checker = false;  // a two-tone checker texture instead of a flat colour
    // cubes and cylinders are free bodies that can be grasped; bowls and plates are fixed targets
    bool movable() const { return shape == Shape::cube || shape == Shape::cylinder; }
    double half_height() const;  // resting half-height (bottom at table top z = 0)
    double support_top() const;  // height an object resting on or in this one sits on
    double xy_tolerance() const;  // how far from the centre an object counts as on/in this one
};

// the agentview camera orbits `lookat`; yaw/pitch turn it in place after orbiting (LIBERO-Plus).
struct Camera {
    Vec3 lookat = {-0.05, 0.0, 0.05};
    double azimuth = 0;     // deg about z; 0 looks from +x towards the robot at -x
    double elevation = 45;  // deg above the table plane
    double distance = 0.75;
    double yaw = 0, pitch = 0;  // deg, in-place turn
    double fovy = 45;
};

struct Light {
    Vec3 dir = {-0.3, 0.2, -1.0};  // direction the light shines along
    std::array<float, 3> diffuse = {0.8f, 0.8f, 0.8f};
    float ambient = 0.3f;
    bool shadows = true;
};

// builtin MuJoCo textures: "flat", "checker" or "gradient", with two colours and random marks.
struct Texture {
    std::string builtin = "flat";
    std::array<float, 3> rgb1 = {0.55f, 0.40f, 0.28f}, rgb2 = {0.45f, 0.32f, 0.22f};
    float marks = 0.05f;  // fraction of random marks (grain)
};

struct Scene {
    std::vector<Object> objects;
    Camera agentview;
    Light light;
    Texture table;
    Texture wall = {"gradient", {0.75f, 0.75f, 0.78f}, {0.55f, 0.55f, 0.6f}, 0.0f};
    Vec3 ee_start = {-0.15, 0.0, 0.25};  // initial grip point
    double ee_yaw_start = 0;             // rad about z
    int image_size = 128;
};

// table top at z = 0, workspace about x in [-0.25, 0.2], y in [-0.3, 0.3]; wall at x = -0.6.
constexpr double table_half_x = 0.4, table_half_y = 0.6, wall_x = -0.6;

std::string to_mjcf(const Scene& s);

// agentview pose from the orbit parameters: position and the camera's x and y axes (MJCF xyaxes).
void camera_pose(const Camera& c, Vec3& pos, Vec3& xaxis, Vec3& yaxis);
// where a world point appears in the agentview image, as (column, row) fractions of the side (0..1 inside the
// image, top-left origin); {-1, -1} behind the camera.
std::array<double, 2> project_to_image(const Camera& c, const Vec3& p);

}  // namespace lit::sim
