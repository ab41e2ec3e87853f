#include "perturb.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <regex>
#include <stdexcept>

namespace lit::sim {

using nlohmann::json;

namespace {

double sign(Rng& rng) { return rng.uniform() < 0.5 ? -1 : 1; }
// a magnitude for a level: at least 80% of the level's full value
double at_level(double per_level, int level, Rng& rng) { return per_level * level * rng.uniform(0.8, 1.0); }
std::array<float, 3> random_rgb(Rng& rng) {
    return {float(rng.uniform(0.1, 0.95)), float(rng.uniform(0.1, 0.95)), float(rng.uniform(0.1, 0.95))};
}
json rgb_json(const std::array<float, 3>& c) { return json::array({c[0], c[1], c[2]}); }
std::array<float, 3> rgb_from(const json& j) { return {j[0].get<float>(), j[1].get<float>(), j[2].get<float>()}; }

// agentview only (LIBERO-Plus): orbit about z up to +-75 deg and up to 15 deg higher, 1-2x distance, +-10 deg turn.
struct CameraViewpoint : Perturbation {
    std::string name() const override { return "camera"; }
    json sample(int level, Rng& rng) const override {
        json p = {{"azimuth", 0.0}, {"elevation", 0.0}, {"distance_scale", 1.0}, {"yaw", 0.0}, {"pitch", 0.0}};
        switch (rng.below(3)) {
        case 0:
            p["kind"] = "orbit";
            p["azimuth"] = sign(rng) * at_level(15, level, rng);
            p["elevation"] = at_level(3, level, rng);
            break;
        case 1:
            p["kind"] = "distance";
            p["distance_scale"] = 1 + at_level(0.2, level, rng);
            break;
        default:
            p["kind"] = "turn";
            p["yaw"] = sign(rng) * at_level(2, level, rng);
            p["pitch"] = sign(rng) * at_level(2, level, rng);
        }
        return p;
    }
    void apply(const json& p, Episode& ep) const override {
        Camera& c = ep.scene.agentview;
        c.azimuth += p["azimuth"].get<double>();
        c.elevation += p["elevation"].get<double>();
        c.distance *= p["distance_scale"].get<double>();
        c.yaw += p["yaw"].get<double>();
        c.pitch += p["pitch"].get<double>();
    }
};

// LIBERO-Plus perturbs the arm's joints along a random unit direction by 0.1-0.5 rad. This robot has no arm, so
// the direction lives in (x, y, z, yaw) of the start pose, 1 rad counting as 0.3 m of travel.
struct RobotInit : Perturbation {
    std::string name() const override { return "robot_init"; }
    json sample(int level, Rng& rng) const override {
        double u[4], n = 0;
        for (double& v : u) v = rng.normal(), n += v * v;
        double norm = 0.1 * level;
        n = std::sqrt(n);
        return {{"dx", 0.3 * norm * u[0] / n}, {"dy", 0.3 * norm * u[1] / n}, {"dz", 0.3 * norm * u[2] / n},
                {"dyaw", norm * u[3] / n}, {"norm", norm}};
    }
    void apply(const json& p, Episode& ep) const override {
        Vec3& s = ep.scene.ee_start;
        s[0] = std::clamp(s[0] + p["dx"].get<double>(), -0.3, 0.2);
        s[1] = std::clamp(s[1] + p["dy"].get<double>(), -0.3, 0.3);
        s[2] = std::clamp(s[2] + p["dz"].get<double>(), 0.1, 0.35);
        ep.scene.ee_yaw_start += p["dyaw"].get<double>();
    }
};

// synonyms (1: verbs, 2: + nouns), a verbose paraphrase (3), conversational padding (4), everything (5).
struct Language : Perturbation {
    std::string name() const override { return "language"; }
    json sample(int level, Rng& rng) const override { return {{"level", level}, {"seed", rng.g()}}; }
    void apply(const json& p, Episode& ep) const override {
        int level = p["level"];
        Rng rng(p["seed"].get<uint64_t>());
        static const std::vector<std::pair<std::string, std::vector<std::string>>> verbs = {
            {"pick up", {"grab", "take", "lift", "get"}},
            {"place it", {"set it", "put it", "drop it", "leave it"}},
            {"put", {"place", "set", "move"}},
            {"stack", {"pile", "place"}},
            {"and then", {"and after that", "then", "and next"}}};
        static const std::vector<std::pair<std::string, std::vector<std::string>>> nouns = {
            {"cube", {"block", "box"}}, {"cylinder", {"can", "tube"}}, {"plate", {"dish", "saucer"}},
            {"bowl", {"basin", "dish bowl"}}};
        static const std::vector<std::string> verbose = {
            "i would like you to {}, please", "could you carefully {} for me", "your job right now is to {} and nothing else",
            "please make sure to {}, taking your time"};
        static const std::vector<std::string> padding = {
            "hello robot, hope you are doing well today.", "we have a lot of work to do on this table.",
            "after this we will clean up the kitchen.", "don't worry about the other things you see."};
        std::string s = ep.instruction;
        auto swap = [&](const auto& table) {
            for (const auto& [from, to] : table) s = std::regex_replace(s, std::regex("\\b" + from + "\\b"), to[rng.below(int(to.size()))]);
        };
        swap(verbs);
        if (level >= 2) swap(nouns);
        if (level == 3 || level == 5) {
            std::string t = verbose[rng.below(int(verbose.size()))];
            s = t.replace(t.find("{}"), 2, s);
        }
        if (level >= 4) s = padding[rng.below(int(padding.size()))] + " " + s;
        if (level == 5) s += " " + padding[rng.below(int(padding.size()))];
        ep.instruction = s;
    }
};

// intensity (dimmer or brighter), direction (tilted by 12 deg per level), colour tint, shadows (a low light).
struct Lighting : Perturbation {
    std::string name() const override { return "lighting"; }
    json sample(int level, Rng& rng) const override {
        Light l;
        const char* kinds[] = {"intensity", "direction", "colour", "shadow"};
        int kind = rng.below(4);
        double tilt = 0, azimuth = rng.uniform(0, 2 * M_PI);
        if (kind == 0) {
            double scale = rng.uniform() < 0.5 ? 1 - 0.17 * level : 1 + 0.3 * level;
            for (float& c : l.diffuse) c = float(std::min(1.0, c * scale));
            l.ambient = float(std::min(1.0, l.ambient * scale));
        } else if (kind == 1) {
            tilt = at_level(12, level, rng);
        } else if (kind == 2) {
            auto hue = random_rgb(rng);
            double mix = 0.15 * level;
            for (int i = 0; i < 3; ++i) l.diffuse[i] = float(l.diffuse[i] * (1 - mix) + hue[i] * mix);
        } else {
            tilt = 10 + 10 * level;  // long shadows
            l.ambient = float(l.ambient * (1 - 0.15 * level));
        }
        if (tilt > 0) {
            double t = tilt * M_PI / 180;
            l.dir = {std::sin(t) * std::cos(azimuth), std::sin(t) * std::sin(azimuth), -std::cos(t)};
        }
        return {{"kind", kinds[kind]}, {"diffuse", rgb_json(l.diffuse)}, {"ambient", l.ambient},
                {"dir", {l.dir[0], l.dir[1], l.dir[2]}}, {"shadows", l.shadows}};
    }
    void apply(const json& p, Episode& ep) const override {
        Light& l = ep.scene.light;
        l.diffuse = rgb_from(p["diffuse"]);
        l.ambient = p["ambient"];
        l.dir = {p["dir"][0], p["dir"][1], p["dir"][2]};
        l.shadows = p["shadows"];
    }
};

// levels 1-2 swap the table's texture, 3-5 the table's and the wall's; contrast and grain grow with the level.
struct Background : Perturbation {
    std::string name() const override { return "background"; }
    json sample(int level, Rng& rng) const override {
        auto texture = [&] {
            const char* builtins[] = {"flat", "checker", "gradient"};
            auto c1 = random_rgb(rng);
            double contrast = 0.12 * level;
            std::array<float, 3> c2 = {float(c1[0] * (1 - contrast)), float(c1[1] * (1 - contrast)), float(c1[2] * (1 - contrast))};
            return json{{"builtin", builtins[rng.below(3)]}, {"rgb1", rgb_json(c1)}, {"rgb2", rgb_json(c2)},
                        {"marks", 0.03 * level}};
        };
        json p = {{"table", texture()}};
        if (level >= 3) p["wall"] = texture();
        return p;
    }
    void apply(const json& p, Episode& ep) const override {
        auto set = [](const json& j, Texture& t) {
            t = {j["builtin"], rgb_from(j["rgb1"]), rgb_from(j["rgb2"]), j["marks"].get<float>()};
        };
        set(p["table"], ep.scene.table);
        if (p.contains("wall")) set(p["wall"], ep.scene.wall);
    }
};

struct Noise : Perturbation {
    std::string name() const override { return "sensor_noise"; }
    json sample(int level, Rng& rng) const override {
        const char* kinds[] = {"motion", "gaussian", "zoom", "fog", "glass"};
        return {{"kind", kinds[rng.below(5)]}, {"level", level}, {"seed", rng.g()}};
    }
    void apply(const json& p, Episode& ep) const override { ep.noise = {p["kind"], p["level"], p["seed"]}; }
};

// distractors: 1-3 extra objects on free spots; jitter: placement regions 1.5x-3.5x the training ranges.
struct Layout : Perturbation {
    std::string name() const override { return "layout"; }
    json sample(int level, Rng& rng) const override {
        bool distract = rng.uniform() < 0.5;
        return {{"kind", distract ? "distractors" : "jitter"}, {"distractors", distract ? 1 + (level - 1) / 2 : 0},
                {"jitter", distract ? 1.0 : 1 + 0.5 * level}, {"seed", rng.g()}};
    }
    void apply(const json& p, Episode& ep) const override {
        double jitter = p["jitter"];
        if (jitter != 1.0) {
            Scene s = sample_scene(*ep.task, ep.seed, jitter);
            ep.scene.objects = s.objects;
        }
        Rng rng(p["seed"].get<uint64_t>());
        for (int i = 0; i < p["distractors"].get<int>(); ++i) {
            Object o{"distractor_" + std::to_string(i), rng.uniform() < 0.5 ? Shape::cube : Shape::cylinder, random_rgb(rng)};
            o.size = rng.uniform(0.015, 0.022);
            o.yaw = rng.uniform(-M_PI, M_PI);
            if (place_free(o, ep.scene.objects, -0.03, 0.0, 0.2, 0.27, rng)) ep.scene.objects.push_back(o);
        }
    }
};

uint64_t mix(uint64_t h, uint64_t v) {  // splitmix64 step, to derive independent seeds per instance
    h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h ^= h >> 30, h *= 0xBF58476D1CE4E5B9ull, h ^= h >> 27, h *= 0x94D049BB133111EBull, h ^= h >> 31;
    return h;
}

}  // namespace

const std::vector<std::unique_ptr<Perturbation>>& perturbations() {
    static const auto all = [] {
        std::vector<std::unique_ptr<Perturbation>> v;
        v.push_back(std::make_unique<CameraViewpoint>());
        v.push_back(std::make_unique<RobotInit>());
        v.push_back(std::make_unique<Language>());
        v.push_back(std::make_unique<Lighting>());
        v.push_back(std::make_unique<Background>());
        v.push_back(std::make_unique<Noise>());
        v.push_back(std::make_unique<Layout>());
        return v;
    }();
    return all;
}

const Perturbation& perturbation(const std::string& name) {
    for (const auto& p : perturbations())
        if (p->name() == name) return *p;
    throw std::runtime_error("unknown perturbation dimension " + name);
}

std::vector<Instance> make_manifest(const std::vector<const Task*>& tasks, int per_level, uint64_t seed) {
    std::vector<Instance> out;
    for (size_t d = 0; d < perturbations().size(); ++d)
        for (int level = 1; level <= 5; ++level)
            for (size_t t = 0; t < tasks.size(); ++t)
                for (int k = 0; k < per_level; ++k) {
                    const Perturbation& p = *perturbations()[d];
                    Rng rng(mix(mix(mix(mix(seed, d), level), t), k));
                    Instance inst{p.name() + "/" + tasks[t]->name + "/" + std::to_string(level) + "/" + std::to_string(k),
                                  p.name(), tasks[t]->name, level, rng.g(), {}};
                    inst.params = p.sample(level, rng);
                    out.push_back(std::move(inst));
                }
    return out;
}

json manifest_to_json(const std::vector<Instance>& instances, uint64_t seed) {
    json list = json::array();
    for (const auto& i : instances)
        list.push_back({{"id", i.id}, {"dimension", i.dimension}, {"level", i.level}, {"task", i.task},
                        {"suite", find_task(i.task).suite}, {"seed", i.seed}, {"params", i.params},
                        {"instruction", instantiate(i).instruction}});
    return {{"format", "lit-sim perturbation manifest v1"}, {"seed", seed}, {"count", instances.size()},
            {"instances", list}};
}

std::vector<Instance> manifest_from_json(const json& j) {
    std::vector<Instance> out;
    for (const auto& i : j.at("instances"))
        out.push_back({i.at("id"), i.at("dimension"), i.at("task"), i.at("level"), i.at("seed"), i.at("params")});
    return out;
}

Episode instantiate(const Instance& inst) {
    Episode ep = make_episode(find_task(inst.task), inst.seed);
    perturbation(inst.dimension).apply(inst.params, ep);
    return ep;
}

void corrupt(const SensorNoise& noise, std::vector<uint8_t>& rgb, int size) {
    if (noise.kind.empty()) return;
    cv::Mat img(size, size, CV_8UC3, rgb.data());
    const double scale = size / 128.0, l = noise.level;  // strengths are given for 128x128 images
    Rng rng(noise.seed);
    cv::Mat out;
    if (noise.kind == "gaussian") {
        cv::GaussianBlur(img, out, cv::Size(0, 0), 2 * l * scale);  // sigma 2-10 px at 128x128
    } else if (noise.kind == "motion") {
        int k = 2 * int(std::ceil(2 * l * scale)) + 1;
        cv::Mat kernel = cv::Mat::zeros(k, k, CV_32F);
        double a = rng.uniform(0, M_PI);
        cv::Point2d c(k / 2.0 - 0.5, k / 2.0 - 0.5), d(std::cos(a) * k / 2.0, std::sin(a) * k / 2.0);
        cv::line(kernel, c - d, c + d, cv::Scalar(1.0), 1, cv::LINE_AA);
        kernel /= cv::sum(kernel)[0];
        cv::filter2D(img, out, -1, kernel);
    } else if (noise.kind == "zoom") {
        cv::Mat acc = cv::Mat::zeros(img.size(), CV_32FC3), f;
        const int n = 8;
        for (int i = 0; i < n; ++i) {
            double z = 1 + 0.06 * l * i / (n - 1);
            cv::Mat m = cv::getRotationMatrix2D(cv::Point2f(size / 2.f, size / 2.f), 0, z), w;
            cv::warpAffine(img, w, m, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
            w.convertTo(f, CV_32FC3);
            acc += f;
        }
        acc /= n;
        acc.convertTo(out, CV_8UC3);
    } else if (noise.kind == "fog") {
        // denser towards the top of the image, where the scene is farther away
        out = img.clone();
        for (int y = 0; y < size; ++y) {
            double alpha = 0.13 * l * (0.6 + 0.4 * (1 - double(y) / size));
            auto* row = out.ptr<uint8_t>(y);
            for (int x = 0; x < 3 * size; ++x) row[x] = uint8_t(row[x] * (1 - alpha) + 215 * alpha);
        }
    } else if (noise.kind == "glass") {
        // blur, shuffle pixels locally, blur again (as ImageNet-C's glass blur)
        cv::GaussianBlur(img, out, cv::Size(0, 0), (0.4 + 0.15 * l) * scale);
        int r = std::max(1, int(std::round(l * scale)));
        for (int it = 0; it < 1 + noise.level / 2; ++it)  // more passes at higher levels, also for tiny images
            for (int y = r; y < size - r; ++y)
                for (int x = r; x < size - r; ++x) {
                    int dy = rng.below(2 * r + 1) - r, dx = rng.below(2 * r + 1) - r;
                    std::swap(out.at<cv::Vec3b>(y, x), out.at<cv::Vec3b>(y + dy, x + dx));
                }
        cv::GaussianBlur(out, out, cv::Size(0, 0), 0.7);
    } else {
        throw std::runtime_error("unknown sensor noise " + noise.kind);
    }
    out.copyTo(img);
}

}  // namespace lit::sim
