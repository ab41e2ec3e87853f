#include "pretrain_data.h"

#include "h5_write.h"
#include "perturb.h"

#include <nlohmann/json.hpp>

#include <H5Cpp.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

namespace lit::sim {

namespace {

using nlohmann::json;

struct NamedColour {
    const char* name;
    std::array<float, 3> rgb;
};
// the tasks' colours (tasks.cpp) and four more; grey is the tasks' bowl
const std::vector<NamedColour>& palette() {
    static const std::vector<NamedColour> p = {
        {"red", {0.8f, 0.12f, 0.1f}},     {"green", {0.15f, 0.6f, 0.2f}},  {"blue", {0.12f, 0.25f, 0.8f}},
        {"yellow", {0.9f, 0.78f, 0.1f}},  {"orange", {0.95f, 0.45f, 0.1f}}, {"white", {0.92f, 0.92f, 0.9f}},
        {"grey", {0.55f, 0.62f, 0.7f}},   {"purple", {0.5f, 0.15f, 0.65f}}, {"black", {0.08f, 0.08f, 0.08f}},
        {"pink", {0.95f, 0.5f, 0.7f}}};
    return p;
}

const Shape kinds[] = {Shape::cube, Shape::cylinder, Shape::bowl, Shape::plate};
const char* number_words[] = {"zero", "one", "two", "three", "four", "five"};

int answer_index(const std::string& word) {
    const auto& a = answer_words();
    auto it = std::find(a.begin(), a.end(), word);
    if (it == a.end()) throw std::logic_error("no answer word " + word);
    return int(it - a.begin());
}

std::string colour_key(const Object& o) { return colour_name(o.rgb) + " " + kind_word(o.shape); }

// a texture drawn from the whole palette range: flat, checker or gradient, random grain
Texture random_texture(Rng& rng) {
    const char* builtins[] = {"flat", "checker", "gradient"};
    std::array<float, 3> c1 = {float(rng.uniform(0.1, 0.95)), float(rng.uniform(0.1, 0.95)), float(rng.uniform(0.1, 0.95))};
    const double contrast = rng.uniform(0.05, 0.5);
    std::array<float, 3> c2 = {float(c1[0] * (1 - contrast)), float(c1[1] * (1 - contrast)), float(c1[2] * (1 - contrast))};
    return {builtins[rng.below(3)], c1, c2, float(rng.uniform(0, 0.15))};
}

}  // namespace

const std::vector<std::string>& kind_words() {
    static const std::vector<std::string> k = [] {
        std::vector<std::string> v;
        for (Shape s : kinds) v.push_back(kind_word(s));
        return v;
    }();
    return k;
}

std::vector<Footprint> footprints(const Env& env, const Scene& scene) {
    const auto& names = colour_names();
    std::vector<Footprint> out;
    for (const Object& o : scene.objects) {
        Footprint f;
        f.colour = int(std::find(names.begin(), names.end(), colour_name(o.rgb)) - names.begin());
        f.kind = int(std::find(std::begin(kinds), std::end(kinds), o.shape) - std::begin(kinds));
        const Vec3 c = env.object_pose(o.name).pos;
        // rings on the top face and half-way down the side: flat bowls and plates spread over several tokens,
        // a cube or cylinder over one or two
        const double top = c[2] + o.half_height(), r_top = o.movable() ? 0.9 * o.size : 0.95 * o.size;
        for (const double z : {top, c[2]})
            for (const double r : {0.0, 0.5 * r_top, r_top})
                for (int k = 0; k < (r > 0 ? 12 : 1); ++k) {
                    const double a = 2 * M_PI * k / 12;
                    const auto uv = project_to_image(scene.agentview, {c[0] + r * std::cos(a), c[1] + r * std::sin(a), z});
                    if (uv[0] >= 0 && uv[0] < 1 && uv[1] >= 0 && uv[1] < 1) f.uv.push_back({float(uv[0]), float(uv[1])});
                }
        out.push_back(std::move(f));
    }
    return out;
}

const std::vector<std::string>& pretrain_objectives() {
    static const std::vector<std::string> o = {"where", "gripper", "exists", "left_of", "count", "colour"};
    return o;
}

const std::vector<std::string>& colour_names() {
    static const std::vector<std::string> n = [] {
        std::vector<std::string> v;
        for (const auto& c : palette()) v.push_back(c.name);
        return v;
    }();
    return n;
}

const std::vector<std::string>& answer_words() {
    static const std::vector<std::string> a = [] {
        std::vector<std::string> v = {"no", "yes"};
        v.insert(v.end(), std::begin(number_words), std::end(number_words));
        v.insert(v.end(), colour_names().begin(), colour_names().end());
        return v;
    }();
    return a;
}

std::string colour_name(const std::array<float, 3>& rgb) {
    const NamedColour* best = nullptr;
    double best_d = 1e9;
    for (const auto& c : palette()) {
        double d = 0;
        for (int i = 0; i < 3; ++i) d += (c.rgb[i] - rgb[i]) * (c.rgb[i] - rgb[i]);
        if (d < best_d) best_d = d, best = &c;
    }
    return best->name;
}

std::string kind_word(Shape s) {
    switch (s) {
    case Shape::cube: return "cube";
    case Shape::cylinder: return "cylinder";
    case Shape::bowl: return "bowl";
    case Shape::plate: return "plate";
    }
    throw std::logic_error("unknown shape");
}

std::string describe(const Object& o) { return std::string(o.checker ? "checkered " : "") + colour_key(o); }

Scene sample_pretrain_scene(uint64_t seed) {
    Rng rng(seed ^ 0x70726574726169ull);  // "pretrai": a stream of its own, never a task layout seed's
    Scene s;
    const int n = 2 + rng.below(4);
    for (int i = 0; i < n; ++i) {
        const double u = rng.uniform();
        Object o;
        o.name = "object_" + std::to_string(i);
        o.shape = u < 0.35 ? Shape::cube : u < 0.65 ? Shape::cylinder : u < 0.8 ? Shape::bowl : Shape::plate;
        const NamedColour& c = palette()[size_t(rng.below(int(palette().size())))];
        for (int k = 0; k < 3; ++k) o.rgb[k] = float(std::clamp(c.rgb[k] + rng.uniform(-0.05, 0.05), 0.0, 1.0));
        o.size = o.shape == Shape::bowl    ? rng.uniform(0.06, 0.08)
                 : o.shape == Shape::plate ? rng.uniform(0.055, 0.07)
                                           : rng.uniform(0.016, 0.024);
        o.checker = o.shape == Shape::cube && rng.uniform() < 0.2;
        o.yaw = o.movable() ? rng.uniform(-M_PI, M_PI) : 0;
        if (place_free(o, s.objects, -0.03, 0.0, 0.19, 0.26, rng)) s.objects.push_back(o);
    }
    if (rng.uniform() < 0.6) s.table = random_texture(rng);
    if (rng.uniform() < 0.5) s.wall = random_texture(rng);
    const double brightness = rng.uniform(0.55, 1.1);
    for (auto& d : s.light.diffuse) d = float(std::min(1.0, d * brightness * rng.uniform(0.85, 1.15)));
    s.light.dir = {rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), -1.0};
    s.light.ambient = float(rng.uniform(0.15, 0.45));
    s.light.shadows = rng.uniform() < 0.8;
    if (rng.uniform() < 0.7) {
        s.agentview.azimuth = rng.uniform(-25, 25);
        s.agentview.elevation = rng.uniform(35, 58);
        s.agentview.distance = rng.uniform(0.65, 0.9);
        s.agentview.yaw = rng.uniform(-4, 4);
        s.agentview.pitch = rng.uniform(-4, 4);
    }
    s.ee_start = {rng.uniform(-0.2, 0.12), rng.uniform(-0.22, 0.22), rng.uniform(0.06, 0.3)};
    s.ee_yaw_start = rng.uniform(-0.8, 0.8);
    return s;
}

Episode task_scene_for_report(uint64_t seed, const std::string& dimension) {
    const auto& tasks = all_tasks();
    const Task& t = tasks[size_t(seed % tasks.size())];
    Episode ep = make_episode(t, (uint64_t(3) << 40) + seed);
    if (dimension.empty()) return ep;
    if (dimension == "language") throw std::runtime_error("pretrain-data: the language dimension rewrites instructions, not scenes");
    Rng rng(seed ^ 0x7265706f7274ull);  // "report"
    const Perturbation& p = perturbation(dimension);
    p.apply(p.sample(1 + rng.below(5), rng), ep);
    return ep;
}

Phrasing phrasing_from_name(const std::string& name) {
    if (name == "train") return Phrasing::train;
    if (name == "heldout") return Phrasing::heldout;
    throw std::runtime_error("pretrain-data: unknown phrasing " + name + " (train, heldout)");
}

const char* phrasing_name(Phrasing p) { return p == Phrasing::train ? "train" : "heldout"; }

const std::vector<std::string>& question_templates(const std::string& objective, Phrasing p) {
    using T = std::vector<std::string>;
    // every word of a held-out template is in some training template: the gate tests phrasing, not new words
    static const std::map<std::string, std::pair<T, T>> templates = {
        {"where", {{"where is {}", "pick up {}", "find {}", "point to {}", "show me {}", "look at {}", "tell me where {} is", "reach for {}"},
                   {"show me where {} is", "point to where {} is", "look for {}", "find me {}"}}},
        {"gripper", {{"where is {}", "find {}", "point to {}", "tell me where {} is"}, {"show me where {} is", "look for {}"}}},
        {"exists", {{"is there a {}", "do you see a {}", "is a {} on the table", "do you notice a {}"},
                    {"is there a {} on the table", "do you notice a {} on the table", "is a {} there"}}},
        // every frame with both sides, so the side word is the answer's only cue (the third backbone, trained when
        // each frame had one side, learnt the frame: docs/results.md); held out: frames of the same words
        {"left_of", {{"is the {} left of the {}", "is the {} right of the {}", "is the {} to the left of the {}",
                      "is the {} to the right of the {}", "is the {} on the left side of the {}", "is the {} on the right side of the {}"},
                     {"is the {} on the left of the {}", "is the {} on the right of the {}", "is the {} to the left side of the {}",
                      "is the {} to the right side of the {}"}}},
        {"count", {{"how many {}s are there", "count the {}s", "how many {}s do you see"}, {"how many {}s do you notice", "count the {}s on the table"}}},
        {"colour", {{"what colour is the {}", "what is the colour of the {}", "tell me the colour of the {}", "which colour does the {} have"},
                    {"what colour does the {} have", "tell me what colour the {} is"}}}};
    const auto it = templates.find(objective);
    if (it == templates.end()) throw std::runtime_error("pretrain-data: no templates for " + objective);
    return p == Phrasing::train ? it->second.first : it->second.second;
}

namespace {
// one of the objective's templates with its "{}" slots filled in order
std::string phrase(const std::string& objective, Phrasing p, Rng& rng, const std::vector<std::string>& referents,
                   std::string* chosen = nullptr) {
    const auto& ts = question_templates(objective, p);
    std::string t = ts[size_t(rng.below(int(ts.size())))];
    if (chosen) *chosen = t;
    for (const std::string& r : referents) t.replace(t.find("{}"), 2, r);
    return t;
}
}  // namespace

std::vector<Question> ask_questions(const Env& env, const Scene& scene, Rng& rng, Phrasing phrasing) {
    const auto& objs = scene.objects;
    std::vector<Vec3> pos;
    for (const auto& o : objs) pos.push_back(env.object_pose(o.name).pos);
    std::map<std::string, int> same;  // colour + kind -> how many objects look like that
    std::map<Shape, int> of_kind;
    for (const auto& o : objs) ++same[colour_key(o)], ++of_kind[o.shape];
    auto unique = [&](size_t i) { return same[colour_key(objs[i])] == 1; };
    auto f3 = [](const Vec3& p) { return std::array<float, 3>{float(p[0]), float(p[1]), float(p[2])}; };
    std::vector<Question> out;

    // where: a unique object by its words, or one of a look-alike pair by where it is (the spatial suite's words)
    {
        const size_t i = size_t(rng.below(int(objs.size())));
        std::string ref;
        if (unique(i)) {
            ref = "the " + describe(objs[i]);
        } else {
            size_t j = i;
            for (size_t k = 0; k < objs.size(); ++k)
                if (k != i && colour_key(objs[k]) == colour_key(objs[i])) j = k;
            const double dy = pos[i][1] - pos[j][1], dx = pos[i][0] - pos[j][0];
            if (same[colour_key(objs[i])] == 2) {
                std::vector<std::string> options;
                if (std::abs(dy) > 0.05) options.push_back(dy < 0 ? "on the left" : "on the right");  // left = -y
                if (std::abs(dx) > 0.05) options.push_back(dx > 0 ? "at the front" : "at the back");
                for (size_t k = 0; k < objs.size(); ++k) {
                    if (k == i || k == j || !unique(k)) continue;
                    const double di = std::hypot(pos[i][0] - pos[k][0], pos[i][1] - pos[k][1]);
                    const double dj = std::hypot(pos[j][0] - pos[k][0], pos[j][1] - pos[k][1]);
                    if (di < 0.6 * dj) options.push_back("next to the " + describe(objs[k]));
                }
                if (!options.empty())
                    ref = "the " + describe(objs[i]) + " " + options[size_t(rng.below(int(options.size())))];
            }
        }
        if (!ref.empty()) out.push_back({"where", phrase("where", phrasing, rng, {ref}), -1, f3(pos[i]), false});
    }
    // gripper: the grip point, from the images only
    {
        const Obs o = env.observe_state();
        out.push_back({"gripper", phrase("gripper", phrasing, rng, {"the gripper"}), -1, {o.ee_pos[0], o.ee_pos[1], o.ee_pos[2]}, true});
    }
    // exists: half the time something in the scene, half the time a look that no object has
    {
        std::string key;
        bool yes = rng.uniform() < 0.5;
        size_t present = 0;
        if (yes) {
            present = size_t(rng.below(int(objs.size())));
            key = colour_key(objs[present]);
        } else {
            for (int attempt = 0; attempt < 20 && key.empty(); ++attempt) {
                std::string k = colour_names()[size_t(rng.below(int(colour_names().size())))] + " " +
                                kind_word(kinds[rng.below(4)]);
                if (!same.count(k)) key = k;
            }
        }
        if (!key.empty()) {
            out.push_back({"exists", phrase("exists", phrasing, rng, {key}), answer_index(yes ? "yes" : "no"), {}, false});
            // a look-alike pair has no one object to point at
            if (yes && unique(present)) out.back().referents = 1, out.back().target = f3(pos[present]);
        }
    }
    // left_of: two objects named uniquely, clearly apart in y
    {
        std::vector<size_t> named;
        for (size_t i = 0; i < objs.size(); ++i)
            if (unique(i)) named.push_back(i);
        if (named.size() >= 2) {
            const size_t a = named[size_t(rng.below(int(named.size())))];
            size_t b = named[size_t(rng.below(int(named.size()) - 1))];
            if (b == a) b = named.back();
            if (std::abs(pos[a][1] - pos[b][1]) > 0.05) {
                std::string t;
                const std::string q = phrase("left_of", phrasing, rng, {describe(objs[a]), describe(objs[b])}, &t);
                const bool asks_left = t.find("left") != std::string::npos;  // left is -y, as the tasks say it
                out.push_back({"left_of", q, answer_index((pos[a][1] < pos[b][1]) == asks_left ? "yes" : "no"), f3(pos[a]), false});
                out.back().referents = 2, out.back().target_b = f3(pos[b]);
            }
        }
    }
    // count: objects of one kind, absent kinds included
    {
        const Shape k = kinds[rng.below(4)];
        out.push_back({"count", phrase("count", phrasing, rng, {kind_word(k)}), answer_index(number_words[of_kind[k]]), {}, false});
    }
    // colour: of the only object of its kind
    {
        std::vector<size_t> alone;
        for (size_t i = 0; i < objs.size(); ++i)
            if (of_kind[objs[i].shape] == 1) alone.push_back(i);
        if (!alone.empty()) {
            const size_t i = alone[size_t(rng.below(int(alone.size())))];
            out.push_back({"colour", phrase("colour", phrasing, rng, {kind_word(objs[i].shape)}),
                           answer_index(colour_name(objs[i].rgb)), f3(pos[i]), false});
            out.back().referents = 1;
        }
    }
    auto pixel_of = [&](const std::array<float, 3>& p) {
        const auto uv = project_to_image(scene.agentview, {p[0], p[1], p[2]});
        return uv[0] >= 0 && uv[0] < 1 && uv[1] >= 0 && uv[1] < 1 ? std::array<float, 2>{float(uv[0]), float(uv[1])}
                                                                  : std::array<float, 2>{-1.f, -1.f};
    };
    for (Question& q : out) {
        if (q.answer < 0) q.referents = 1;
        if (q.referents >= 1) q.point = pixel_of(q.target);
        if (q.referents == 2) q.point_b = pixel_of(q.target_b);
    }
    return out;
}

long write_pretrain_data(Env& env, const std::string& path, int scenes, uint64_t seed, const std::string& source,
                         Phrasing phrasing) {
    if (scenes < 1) throw std::runtime_error("pretrain-data: --scenes must be at least 1");
    const bool wide = source == "wide";
    if (!wide && source != "tasks" && source.rfind("tasks:", 0) != 0)
        throw std::runtime_error("pretrain-data: unknown source " + source + " (wide, tasks, tasks:<dimension>)");
    const std::string dimension = source.size() > 6 ? source.substr(6) : "";
    std::vector<uint8_t> agentview, wrist;
    std::vector<float> state;
    json questions = json::array(), scene_footprints = json::array();
    int size = 0;
    for (int i = 0; i < scenes; ++i) {
        const uint64_t scene_seed = seed * 1000003ull + uint64_t(i);
        Episode ep;
        if (wide) ep.scene = sample_pretrain_scene(scene_seed);
        else ep = task_scene_for_report(scene_seed, dimension);
        env.load(ep.scene);
        Obs o = env.observe();
        if (!ep.noise.kind.empty()) corrupt(ep.noise, o.agentview, o.size);
        size = o.size;
        agentview.insert(agentview.end(), o.agentview.begin(), o.agentview.end());
        wrist.insert(wrist.end(), o.wrist.begin(), o.wrist.end());
        const auto s = o.state();
        state.insert(state.end(), s.begin(), s.end());
        json fp = json::array();
        for (const Footprint& f : footprints(env, ep.scene)) fp.push_back({{"colour", f.colour}, {"kind", f.kind}, {"uv", f.uv}});
        scene_footprints.push_back(fp);
        Rng rng(scene_seed ^ 0x717565737469ull);
        for (const Question& q : ask_questions(env, ep.scene, rng, phrasing))
            questions.push_back({{"scene", i}, {"objective", q.objective}, {"text", q.text}, {"answer", q.answer},
                                 {"target", q.target}, {"hide_state", q.hide_state}, {"point", q.point},
                                 {"point_b", q.point_b}});
    }
    json instructions = json::array();
    for (const Task& t : all_tasks()) instructions.push_back(t.instruction);
    H5::Exception::dontPrint();
    try {
        H5::H5File f(path, H5F_ACC_TRUNC);
        H5::Group root = f.openGroup("/");
        const hsize_t n = hsize_t(scenes), s = hsize_t(size);
        h5::write(root, "agentview", {n, s, s, 3}, agentview);
        h5::write(root, "wrist", {n, s, s, 3}, wrist);
        h5::write(root, "state", {n, 8}, state);
        h5::text(root, "questions", questions.dump());
        h5::text(root, "footprints", scene_footprints.dump());
        h5::attr(root, "kinds", json(kind_words()).dump());
        h5::attr(root, "colours", json(colour_names()).dump());
        h5::attr(root, "answers", json(answer_words()).dump());
        h5::attr(root, "objectives", json(pretrain_objectives()).dump());
        h5::attr(root, "instructions", instructions.dump());
        // the templates that asked the questions: a file says which phrasing it holds even after they change
        json templates = json::object();
        for (const auto& o : pretrain_objectives()) templates[o] = question_templates(o, phrasing);
        h5::attr(root, "generator", json{{"seed", seed}, {"scenes", scenes}, {"image_size", size}, {"source", source},
                                             {"phrasing", phrasing_name(phrasing)}, {"templates", templates}}.dump());
    } catch (const H5::Exception& e) {
        throw std::runtime_error("HDF5: cannot write " + path + ": " + e.getDetailMsg());
    }
    return long(questions.size());
}

}  // namespace lit::sim
