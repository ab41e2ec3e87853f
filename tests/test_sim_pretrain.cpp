// test_sim_pretrain: the pretraining data's labels agree with the scene they describe - counts, presence,
// colours and left/right with the scene's own object list, positions with the rendered image (the pixels at the
// labelled position change when that object is taken away) - and the file holds what was asked.
#include "perturb.h"
#include "pretrain_data.h"
#include "scene.h"

#include <H5Cpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <regex>
#include <set>
#include <sstream>

namespace {

using namespace lit::sim;

// the agentview pixel (column, row) a world point projects to, as MuJoCo's camera sees it
std::array<int, 2> project(const Camera& c, const std::array<float, 3>& p, int size) {
    Vec3 pos, x, y;
    camera_pose(c, pos, x, y);
    const Vec3 z = {x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]};  // backwards
    const double d[3] = {p[0] - pos[0], p[1] - pos[1], p[2] - pos[2]};
    auto dot = [&](const Vec3& a) { return d[0] * a[0] + d[1] * a[1] + d[2] * a[2]; };
    const double f = 0.5 * size / std::tan(c.fovy * M_PI / 360), depth = -dot(z);
    return {int(std::lround(0.5 * size + f * dot(x) / depth)), int(std::lround(0.5 * size - f * dot(y) / depth))};
}

// the mean absolute difference of two images over a 5x5 window
double window_change(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b, int size, std::array<int, 2> at) {
    double sum = 0;
    int n = 0;
    for (int r = at[1] - 2; r <= at[1] + 2; ++r)
        for (int c = at[0] - 2; c <= at[0] + 2; ++c) {
            if (r < 0 || c < 0 || r >= size || c >= size) continue;
            for (int k = 0; k < 3; ++k, ++n) sum += std::abs(int(a[(size_t(r) * size + c) * 3 + k]) - int(b[(size_t(r) * size + c) * 3 + k]));
        }
    return n ? sum / n : 0;
}

// the one object a description names ("the checkered blue cube on the left" names one of two blue cubes)
std::vector<size_t> named_by(const Scene& s, const std::string& text) {
    std::vector<size_t> out;
    for (size_t i = 0; i < s.objects.size(); ++i) {
        const std::string d = "the " + describe(s.objects[i]);
        const size_t at = text.find(d);
        // "the blue cube" must not match inside "the checkered blue cube"
        if (at != std::string::npos && (at + d.size() == text.size() || text[at + d.size()] == ' ')) out.push_back(i);
    }
    return out;
}

// `words` occurs in `text` as whole words
bool has_words(const std::string& text, const std::string& words) {
    const std::string padded = " " + text + " ";
    return padded.find(" " + words + " ") != std::string::npos;
}

// text is a template with each "{}" filled by some words
bool fits_a_template(const std::string& text, const std::vector<std::string>& templates) {
    for (const std::string& t : templates) {
        std::string pattern;
        for (size_t i = 0; i < t.size(); ++i) pattern += t.compare(i, 2, "{}") == 0 ? (++i, std::string("[a-z ]+")) : std::string(1, t[i]);
        if (std::regex_match(text, std::regex(pattern))) return true;
    }
    return false;
}

std::set<std::string> words_of(const std::string& text) {
    std::set<std::string> out;
    std::istringstream in(text);
    for (std::string w; in >> w;) out.insert(w);
    return out;
}

TEST(SimPretrain, LabelsAgreeWithTheSceneAndTheImage) {
    constexpr int size = 96;
    Env env(size);
    std::map<std::string, int> asked;
    int where_checked = 0, where_seen = 0;
    // the pretraining scenes, and the report's task layouts in distribution and under the scene shifts
    std::vector<Scene> scenes;
    for (uint64_t seed = 0; seed < 30; ++seed) scenes.push_back(sample_pretrain_scene(seed));
    for (const char* dim : {"", "camera", "layout", "lighting", "background", "robot_init"})
        for (uint64_t seed = 0; seed < 3; ++seed) scenes.push_back(task_scene_for_report(seed, dim).scene);
    for (uint64_t seed = 0; seed < scenes.size(); ++seed) {
        const Scene& scene = scenes[seed];
        ASSERT_GE(scene.objects.size(), 1u);
        env.load(scene);
        Rng rng(seed);
        // every other scene in the paraphrase gate's phrasings
        const Phrasing phrasing = seed % 2 ? Phrasing::heldout : Phrasing::train;
        const std::vector<Question> qs = ask_questions(env, scene, rng, phrasing);
        const Obs before = env.observe();
        auto expect_refers_to = [&](const std::array<float, 3>& target, const Object& o) {
            const Vec3 p = env.object_pose(o.name).pos;
            EXPECT_LT(std::hypot(p[0] - target[0], p[1] - target[1]), 1e-4) << o.name;
        };
        auto expect_points_at = [&](const std::array<float, 2>& point, bool refers, const std::array<float, 3>& target) {
            if (!refers) {
                EXPECT_LT(point[0], 0.f);
                return;
            }
            const auto px = project(scene.agentview, target, size);
            const bool on_image = px[0] >= 0 && px[0] < size && px[1] >= 0 && px[1] < size;
            if (!on_image || point[0] < 0) {
                EXPECT_EQ(on_image, point[0] >= 0) << "pixel " << px[0] << "," << px[1];
                return;
            }
            EXPECT_NEAR(point[0] * size, px[0], 1.0);
            EXPECT_NEAR(point[1] * size, px[1], 1.0);
        };
        for (const Question& q : qs) {
            ++asked[q.objective];
            SCOPED_TRACE(q.text);
            const std::string answer = q.answer >= 0 ? answer_words().at(size_t(q.answer)) : "";
            // the question is one of its phrasing's templates, whichever it is asked in
            EXPECT_TRUE(fits_a_template(q.text, question_templates(q.objective, phrasing)));
            if (q.objective == "count") {
                int n = 0, kinds_named = 0;
                for (const Shape k : {Shape::cube, Shape::cylinder, Shape::bowl, Shape::plate}) {
                    if (!has_words(q.text, kind_word(k) + "s")) continue;
                    ++kinds_named;
                    for (const auto& o : scene.objects) n += o.shape == k;
                }
                ASSERT_EQ(kinds_named, 1);
                const char* words[] = {"zero", "one", "two", "three", "four", "five"};
                EXPECT_EQ(answer, words[n]);
            } else if (q.objective == "exists") {
                std::vector<const Object*> looks;
                for (const auto& o : scene.objects)
                    if (has_words(q.text, colour_name(o.rgb) + " " + kind_word(o.shape))) looks.push_back(&o);
                EXPECT_EQ(answer, looks.empty() ? "no" : "yes");
                // it refers to the object only when one object has the look
                EXPECT_EQ(q.referents, looks.size() == 1 ? 1 : 0);
                if (looks.size() == 1) expect_refers_to(q.target, *looks[0]);
            } else if (q.objective == "colour") {
                const Object* only = nullptr;
                for (const auto& o : scene.objects)
                    if (has_words(q.text, kind_word(o.shape))) {
                        EXPECT_EQ(only, nullptr) << "the question names a kind two objects share";
                        only = &o;
                    }
                ASSERT_NE(only, nullptr);
                EXPECT_EQ(answer, colour_name(only->rgb));
                EXPECT_EQ(q.referents, 1);
                expect_refers_to(q.target, *only);
            } else if (q.objective == "left_of") {
                // the two objects named, in the order the question names them
                std::vector<std::pair<size_t, size_t>> at;  // (position in the text, object)
                for (size_t i = 0; i < scene.objects.size(); ++i) {
                    const size_t p = (" " + q.text + " ").find(" the " + describe(scene.objects[i]) + " ");
                    if (p != std::string::npos) at.push_back({p, i});
                }
                std::sort(at.begin(), at.end());
                ASSERT_EQ(at.size(), 2u);
                const double ya = env.object_pose(scene.objects[at[0].second].name).pos[1];
                const double yb = env.object_pose(scene.objects[at[1].second].name).pos[1];
                const bool left = has_words(q.text, "left"), right = has_words(q.text, "right");
                ASSERT_NE(left, right) << "the question must ask one side";
                EXPECT_EQ(answer, (left ? ya < yb : ya > yb) ? "yes" : "no");  // left is -y, as the tasks name it
                EXPECT_EQ(q.referents, 2);
                expect_refers_to(q.target, scene.objects[at[0].second]);
                expect_refers_to(q.target_b, scene.objects[at[1].second]);
            } else if (q.objective == "gripper") {
                EXPECT_EQ(q.referents, 1);
                EXPECT_TRUE(q.hide_state);
                for (int k = 0; k < 3; ++k) EXPECT_FLOAT_EQ(q.target[k], before.ee_pos[k]);
            } else if (q.objective == "where") {
                ASSERT_EQ(q.answer, -1);
                EXPECT_EQ(q.referents, 1);
                const auto named = named_by(scene, q.text);
                ASSERT_GE(named.size(), 1u);
                // the labelled object is the one at the target (a look-alike pair names both; the target picks one)
                const Object* hit = nullptr;
                for (size_t i : named) {
                    const Vec3 p = env.object_pose(scene.objects[i].name).pos;
                    if (std::hypot(p[0] - q.target[0], p[1] - q.target[1]) < 1e-4) hit = &scene.objects[i];
                }
                ASSERT_NE(hit, nullptr);
                const Object& o = *hit;
                if (!o.movable()) continue;
                // take the object away: the image changes where the label says it is
                env.place_object(o.name, {0.0, 0.0, -1.0});
                const Obs after = env.observe();
                env.load(scene);
                ++where_checked;
                where_seen += window_change(before.agentview, after.agentview, size, project(scene.agentview, q.target, size)) > 20;
            }
            // every pointing label is its referent's pixel (seen where the object was taken away, above), and a
            // question without a referent points nowhere
            expect_points_at(q.point, q.referents >= 1, q.target);
            expect_points_at(q.point_b, q.referents == 2, q.target_b);
        }
    }
    for (const auto& o : pretrain_objectives()) EXPECT_GE(asked[o], 5) << o << " is rarely asked";
    ASSERT_GE(where_checked, 10);
    // occlusion by another object or the gripper may hide a few
    EXPECT_GE(where_seen, where_checked * 8 / 10) << where_seen << " of " << where_checked;
}

TEST(SimPretrain, FootprintsLieOnTheirObjectsInTheImage) {
    // the dense "what is here" labels: each object's projected points must be pixels of that object, so taking
    // the object away changes the image there; colour and kind are the object's own
    constexpr int size = 96;
    Env env(size);
    int points = 0, changed = 0, objects = 0;
    for (uint64_t seed = 100; seed < 120; ++seed) {
        const Scene scene = sample_pretrain_scene(seed);
        env.load(scene);
        const Obs before = env.observe();
        const std::vector<Footprint> fps = footprints(env, scene);
        ASSERT_EQ(fps.size(), scene.objects.size());
        for (size_t i = 0; i < fps.size(); ++i) {
            const Object& o = scene.objects[i];
            EXPECT_EQ(colour_names().at(size_t(fps[i].colour)), colour_name(o.rgb));
            EXPECT_EQ(kind_words().at(size_t(fps[i].kind)), kind_word(o.shape));
            if (!o.movable() || fps[i].uv.empty()) continue;
            env.place_object(o.name, {0.0, 0.0, -1.0});
            const Obs after = env.observe();
            env.load(scene);
            ++objects;
            for (const auto& uv : fps[i].uv) {
                ++points;
                changed += window_change(before.agentview, after.agentview, size,
                                         {int(uv[0] * size), int(uv[1] * size)}) > 20;
            }
        }
    }
    ASSERT_GE(objects, 20);
    // rim points can fall just off a small object's silhouette, and the gripper or another object may occlude
    EXPECT_GE(changed, points * 7 / 10) << changed << " of " << points;
}

TEST(SimPretrain, WideScenesVaryEveryFactor) {
    std::set<std::string> looks, tables;
    std::set<int> counts;
    std::set<long> azimuths;
    for (uint64_t seed = 0; seed < 200; ++seed) {
        const Scene s = sample_pretrain_scene(seed);
        counts.insert(int(s.objects.size()));
        for (const auto& o : s.objects) looks.insert(describe(o));
        tables.insert(s.table.builtin);
        azimuths.insert(std::lround(s.agentview.azimuth));
    }
    EXPECT_GE(counts.size(), 4u);
    EXPECT_GE(looks.size(), 30u);  // of 10 colours x 4 kinds, plus checkered cubes
    EXPECT_EQ(tables.size(), 3u);
    EXPECT_GE(azimuths.size(), 20u);
}

TEST(SimPretrain, HeldOutPhrasingsAreNewTemplatesOfKnownWordsAndNotTheManifestsRewrites) {
    // the words the language perturbation brings into the tasks' instructions (its synonym levels)
    std::set<std::string> rewrite_words, task_words;
    for (const Task& t : all_tasks()) {
        const auto w = words_of(t.instruction);
        task_words.insert(w.begin(), w.end());
    }
    Rng rng(11);
    for (int i = 0; i < 400; ++i) {
        Episode ep = make_episode(all_tasks()[size_t(i) % all_tasks().size()], uint64_t(i));
        const Perturbation& p = perturbation("language");
        p.apply(p.sample(2, rng), ep);
        for (const auto& w : words_of(ep.instruction))
            if (!task_words.count(w)) rewrite_words.insert(w);
    }
    ASSERT_TRUE(rewrite_words.count("block") || rewrite_words.count("box")) << "the manifest's noun synonyms";
    // the vocabulary pretraining builds holds every training template's words
    std::set<std::string> trained;
    for (const auto& o : pretrain_objectives())
        for (const auto& t : question_templates(o, Phrasing::train)) {
            const auto w = words_of(t);
            trained.insert(w.begin(), w.end());
        }
    for (const auto& o : pretrain_objectives()) {
        for (const Phrasing p : {Phrasing::train, Phrasing::heldout})
            for (const auto& t : question_templates(o, p))
                for (const auto& w : words_of(t)) EXPECT_FALSE(rewrite_words.count(w)) << o << ": \"" << t << "\" uses the manifest's " << w;
        for (const auto& t : question_templates(o, Phrasing::heldout)) {
            const auto& train = question_templates(o, Phrasing::train);
            EXPECT_EQ(std::find(train.begin(), train.end(), t), train.end()) << o << ": \"" << t << "\" is also trained on";
            for (const auto& w : words_of(t)) {
                if (w.find("{}") == std::string::npos) {
                    EXPECT_TRUE(trained.count(w)) << o << ": \"" << t << "\" has the untrained word " << w;
                }
            }
        }
    }
    // left_of asks every frame with both sides, in both phrasings: the side word, not the frame, gives the answer
    for (const Phrasing p : {Phrasing::train, Phrasing::heldout}) {
        const auto& ts = question_templates("left_of", p);
        for (const auto& t : ts) {
            std::string mirror = t;
            const bool left = t.find("left") != std::string::npos;
            mirror.replace(mirror.find(left ? "left" : "right"), left ? 4 : 5, left ? "right" : "left");
            EXPECT_NE(std::find(ts.begin(), ts.end(), mirror), ts.end()) << "\"" << t << "\" is never asked with the other side";
        }
    }
    EXPECT_THROW(phrasing_from_name("paraphrased"), std::runtime_error);
}

TEST(SimPretrain, FileHoldsTheScenesAndTheirQuestions) {
    const std::string path = (std::filesystem::temp_directory_path() / ("pretrain_" + std::to_string(::getpid()) + ".hdf5")).string();
    Env env(32);
    const long n = write_pretrain_data(env, path, 6, 7);
    H5::H5File f(path, H5F_ACC_RDONLY);
    H5::DataSet images = f.openDataSet("agentview");
    hsize_t dims[4];
    images.getSpace().getSimpleExtentDims(dims);
    EXPECT_EQ(dims[0], 6u);
    EXPECT_EQ(dims[1], 32u);
    H5::DataSet text = f.openDataSet("questions");
    hsize_t len;
    text.getSpace().getSimpleExtentDims(&len);
    std::string json(len, '\0');
    text.read(json.data(), H5::PredType::NATIVE_UINT8);
    const auto q = nlohmann::json::parse(json);
    EXPECT_EQ(long(q.size()), n);
    // scene 2 of seed 7 asks what ask_questions asks of it
    env.load(sample_pretrain_scene(7 * 1000003ull + 2));
    Rng rng((7 * 1000003ull + 2) ^ 0x717565737469ull);
    const auto again = ask_questions(env, sample_pretrain_scene(7 * 1000003ull + 2), rng);
    std::vector<std::string> stored;
    for (const auto& e : q)
        if (e["scene"] == 2) stored.push_back(e["text"]);
    ASSERT_EQ(stored.size(), again.size());
    for (size_t i = 0; i < again.size(); ++i) EXPECT_EQ(stored[i], again[i].text);
    // the file names the templates that asked its questions
    {
        const H5::Attribute a = f.openGroup("/").openAttribute("generator");
        std::string g;
        a.read(a.getStrType(), g);
        const auto generator = nlohmann::json::parse(g);
        for (const auto& o : pretrain_objectives())
            EXPECT_EQ(generator["templates"][o].get<std::vector<std::string>>(), question_templates(o, Phrasing::train)) << o;
    }
    std::filesystem::remove(path);
    EXPECT_THROW(write_pretrain_data(env, path, 0, 7), std::runtime_error);
    EXPECT_THROW(write_pretrain_data(env, path, 2, 7, "tasks:language"), std::runtime_error);
    EXPECT_THROW(write_pretrain_data(env, path, 2, 7, "everything"), std::runtime_error);
    EXPECT_THROW(write_pretrain_data(env, path, 2, 7, "tasks:nonsense"), std::runtime_error);
}

}  // namespace
