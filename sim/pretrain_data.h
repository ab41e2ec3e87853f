// pretrain_data.h - vision-language pretraining data for the backbone: rendered scenes and questions about them whose
// answers come from the simulator's own state (issue 10's "pretrained backbone, made here").
//
//   Env env(64);
//   Scene s = sample_pretrain_scene(seed);                // wider than any task: kinds, colours, textures, views
//   env.load(s);
//   std::vector<Question> q = ask_questions(env, s, rng);  // labels read from env after the scene settled
//   write_pretrain_data(env, "pre.hdf5", 20000, seed);       // what `lit-sim pretrain-data` runs
//
// Objectives (docs/pretraining.md): `where` (a referring expression -> that object's centre), `gripper` (the grip
// point from the images alone: the state row is blanked), `exists` and `left_of` (yes/no), `count` (zero..five)
// and `colour` (multiple choice over the colour names). Answers of the classification objectives index
// answer_words(); the regression objectives have answer -1 and a target in metres.
#pragma once

#include "env.h"
#include "tasks.h"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace lit::sim {

struct Question {
    std::string objective, text;
    int answer = -1;                 // index into answer_words(); -1 for where / gripper
    std::array<float, 3> target{};   // where / gripper: world position (m)
    bool hide_state = false;         // gripper: the state row must not give the answer away
    // where / gripper: the target's agentview pixel as fractions of the side, (column, row); -1 off the image.
    // The trainer points at the visual token holding it (camera-invariant, dense: docs/pretraining.md).
    std::array<float, 2> point{-1.f, -1.f};
    // what the question is about, for the head that answers from where it points (docs/pretraining.md, "The head"):
    // 1 - target is the object (colour, exists when present; where and gripper always), 2 - also target_b, the
    // second object of left_of; point and point_b are their agentview pixels
    int referents = 0;
    std::array<float, 3> target_b{};
    std::array<float, 2> point_b{-1.f, -1.f};
};

// what covers the agentview image where one object lies: its colour (index into colour_names()), its kind
// (index into kind_words()) and points of its top and side surfaces projected to (column, row) fractions of the
// side. The trainer labels each visual token with the object most of whose points fall in it, or none (dense
// supervision of every token: docs/pretraining.md, "what is here").
struct Footprint {
    int colour = 0, kind = 0;
    std::vector<std::array<float, 2>> uv;
};
std::vector<Footprint> footprints(const Env& env, const Scene& scene);
const std::vector<std::string>& kind_words();  // cube cylinder bowl plate

const std::vector<std::string>& pretrain_objectives();  // where gripper exists left_of count colour
const std::vector<std::string>& answer_words();          // no yes zero..five, then colour_names()
const std::vector<std::string>& colour_names();          // the palette pretraining scenes are coloured from
// the palette name nearest to an RGB colour (task objects are described this way too)
std::string colour_name(const std::array<float, 3>& rgb);
// "checkered blue cube", "white plate"
std::string describe(const Object& o);
std::string kind_word(Shape s);

// 2-5 objects of every kind, palette colours (jittered), checker textures, random layout; random table and wall
// textures, lighting, agentview orbit and gripper start. Never the tasks' sample_scene nor the perturbation
// manifest's instances: their seeds stay held out.
Scene sample_pretrain_scene(uint64_t seed);

// the report's other scenes: the tasks' own layouts (sample_scene, layout seed 3 * 2^40 + seed, disjoint from the
// demonstrations' and the evaluations'), optionally under one LIBERO-Plus dimension at a random level 1-5 drawn
// from `seed` (never the manifest's instances). `perturbation` "" for none; "language" is refused (the questions
// are pretraining's own words). The episode carries the sensor noise to apply to the agentview image.
Episode task_scene_for_report(uint64_t seed, const std::string& perturbation);

// the phrasings a question is asked in: pretraining trains on `train`; the paraphrase gate asks the same things in
// `heldout`, other templates made of the training templates' words, so a word-level vocabulary can read them
// (docs/pretraining.md, "Phrasings"). Neither uses the perturbation manifest's rewrites (grab, block, can, dish ...).
enum class Phrasing { train, heldout };
Phrasing phrasing_from_name(const std::string& name);  // "train" | "heldout", else throws
const char* phrasing_name(Phrasing p);
// an objective's templates; each "{}" takes a referent in order ("the red cube", "red cube", "cube"). left_of's
// templates say "left" or "right": the answer is yes when the first referent lies on that side of the second.
const std::vector<std::string>& question_templates(const std::string& objective, Phrasing p);

// questions about the scene env holds (loaded and settled): one per objective where the scene allows one.
std::vector<Question> ask_questions(const Env& env, const Scene& scene, Rng& rng, Phrasing phrasing = Phrasing::train);

// renders `scenes` scenes drawn from `seed` with env and writes them with their questions (HDF5: agentview,
// wrist (N, s, s, 3) uint8, state (N, 8), questions and footprints (JSON text as uint8 bytes: the footprints
// per scene, in scene order); attributes answers, objectives, kinds, colours,
// instructions (the tasks', for the vocabulary), generator). Returns the number of questions.
// `source` "wide" (sample_pretrain_scene, what pretraining trains on) or "tasks" / "tasks:<dimension>"
// (task_scene_for_report, for the held-out report).
long write_pretrain_data(Env& env, const std::string& path, int scenes, uint64_t seed, const std::string& source = "wide",
                         Phrasing phrasing = Phrasing::train);

}  // namespace lit::sim
