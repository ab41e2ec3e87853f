// test_pretrain: backbone pretraining on rendered scenes - the loss falls on real pretrain-data, the checkpoint's
// vocabulary covers the tasks' instructions, and every variant's every stage starts from the pretrained backbone
// through backbone_init, tensor for tensor.
#include "pretrain.h"
#include "trainer.h"

#include "env.h"
#include "pretrain_data.h"
#include "tasks.h"
#include "lit/tokenizer.h"

#include <H5Cpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <numeric>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace lit;
using namespace lit::train;
using torch::Tensor;

namespace {

class TrainPretrain : public ::testing::Test {
protected:
    static inline fs::path dir;
    static inline std::string checkpoint;
    static inline std::vector<nlohmann::json> log;

    // one tiny pretraining run shared by the tests: 300 rendered scenes, 300 steps
    static void SetUpTestSuite() {
        dir = fs::temp_directory_path() / ("lit_pretrain_" + std::to_string(::getpid()));
        fs::create_directories(dir);
        sim::Env env(16);
        sim::write_pretrain_data(env, (dir / "train.hdf5").string(), 300, 5);
        sim::write_pretrain_data(env, (dir / "heldout.hdf5").string(), 60, 6);
        sim::write_pretrain_data(env, (dir / "tasks_camera.hdf5").string(), 20, 6, "tasks:camera");
        TrainConfig cfg = train_config_from_yaml_file("configs/pretrain/conv64.yaml");
        cfg.model = config_from_yaml_file("configs/models/tiny.yaml");
        cfg.steps = 300, cfg.batch_size = 32, cfg.log_every = 10, cfg.warmup_steps = 20, cfg.checkpoint_every = 1000;
        PretrainOptions o;
        o.out_dir = (dir / "run").string(), o.threads = 1, o.progress = false, o.eval_every = 300;
        o.answer_from = AnswerFrom::pointed;
        o.report_sets = {{"tasks_camera", (dir / "tasks_camera.hdf5").string()}};
        const PretrainResult r = run_pretraining(cfg, {(dir / "train.hdf5").string()}, {(dir / "heldout.hdf5").string()}, o);
        checkpoint = r.checkpoint;
        std::ifstream in(dir / "run" / "pretrain_log.jsonl");
        for (std::string line; std::getline(in, line);) log.push_back(nlohmann::json::parse(line));
    }
    static void TearDownTestSuite() { fs::remove_all(dir); }
};

TEST_F(TrainPretrain, LowersItsLossOnRenderedScenes) {
    ASSERT_EQ(log.size(), 30u);
    auto mean_loss = [&](size_t begin, size_t end) {
        double s = 0;
        for (size_t i = begin; i < end; ++i) s += log[i]["loss"].get<double>();
        return s / double(end - begin);
    };
    const double first = mean_loss(0, 5), last = mean_loss(25, 30);
    // 300 steps of a tiny model on questions in many phrasings: a fifth lower is what it reaches (0.80 of the first)
    EXPECT_LT(last, 0.85 * first) << "first " << first << ", last " << last;
    // the report names every objective with its chance level
    const auto report = nlohmann::json::parse(std::ifstream(dir / "run" / "pretrain_report.json"));
    for (const auto& o : sim::pretrain_objectives()) {
        ASSERT_TRUE(report["heldout"].contains(o)) << o;
        EXPECT_TRUE(report["sets"]["tasks_camera"].contains(o)) << o;
        EXPECT_TRUE(report["heldout"][o].contains("chance_accuracy") || report["heldout"][o].contains("chance_error_cm")) << o;
        // a classification's confusion (truth -> guess) holds every question once, its diagonal the accuracy
        const auto& r = report["heldout"][o];
        if (!r.contains("accuracy")) continue;
        int all = 0, right = 0;
        for (const auto& [truth, guesses] : r["confusion"].items())
            for (const auto& [guess, n] : guesses.items()) all += n.get<int>(), right += truth == guess ? n.get<int>() : 0;
        EXPECT_EQ(all, r["questions"].get<int>()) << o;
        EXPECT_NEAR(double(right) / all, r["accuracy"].get<double>(), 1e-9) << o;
    }
    // the pointed head is scored on finding the classification questions' referents too
    EXPECT_EQ(report["answer_from"], "pointed");
    for (const char* o : {"colour", "left_of", "exists"}) {
        ASSERT_TRUE(report["heldout"][o].contains("referent_pointing_accuracy")) << o;
        EXPECT_GT(report["heldout"][o]["referents"].get<int>(), 0) << o;
    }
    // left_of points at two objects per question, colour at one
    EXPECT_GT(report["heldout"]["left_of"]["referents"].get<int>(), report["heldout"]["left_of"]["questions"].get<int>());
    EXPECT_LE(report["heldout"]["colour"]["referents"].get<int>(), report["heldout"]["colour"]["questions"].get<int>());
    // the dense "what is here" objective is scored on the tokens objects cover, beside its chance
    ASSERT_TRUE(report["heldout"].contains("here"));
    EXPECT_GT(report["heldout"]["here"]["tokens"].get<int>(), 20);
    EXPECT_TRUE(report["heldout"]["here"].contains("chance_colour_accuracy"));
    EXPECT_GT(log.back()["here_loss"].get<double>(), 0.0);
}

TEST_F(TrainPretrain, VocabularyCoversEveryTaskInstruction) {
    const Checkpoint ck = Checkpoint::open(checkpoint);
    const auto vocab = nlohmann::json::parse(ck.metadata().at("vocabulary")).get<std::vector<std::string>>();
    const Tokenizer tok(vocab);
    for (const auto& t : sim::all_tasks()) {
        std::vector<std::string> unknown;
        tok.encode(t.instruction, 64, &unknown);
        EXPECT_TRUE(unknown.empty()) << t.instruction << ": " << unknown.front();
    }
}

TEST_F(TrainPretrain, EveryVariantStartsFromThePretrainedBackbone) {
    const Checkpoint ck = Checkpoint::open(checkpoint);
    const int vocab = int(nlohmann::json::parse(ck.metadata().at("vocabulary")).size());
    int stages = 0;
    for (const auto& entry : fs::directory_iterator("configs/train")) {
        TrainConfig cfg = train_config_from_yaml_file(entry.path().string());
        if (!cfg.init.empty()) continue;  // continuing a run loads every tensor from it instead
        cfg.model = config_from_yaml_file("configs/models/tiny.yaml");
        cfg.backbone_init = checkpoint;
        for (int k = 0; k < int(cfg.stages.size()); ++k, ++stages) {
            SCOPED_TRACE(entry.path().filename().string() + " stage " + std::to_string(k));
            TorchPolicy p = build_stage_model(cfg, k, vocab, nullptr);
            int backbone = 0;
            for (const auto& [name, t] : named_tensors(p)) {
                if (name.rfind("backbone.", 0) != 0) continue;
                const TensorView& v = ck.tensor(name);
                const torch::Tensor c = t.detach().contiguous();
                ASSERT_EQ(size_t(c.numel()), v.numel) << name;
                double diff = 0;
                for (size_t i = 0; i < v.numel; ++i) diff = std::max(diff, double(std::abs(c.data_ptr<float>()[i] - v.data[i])));
                EXPECT_EQ(diff, 0.0) << name << " is not the pretrained tensor";
                ++backbone;
            }
            EXPECT_GT(backbone, 10);
        }
    }
    EXPECT_GE(stages, 10);  // eight variants, most with two stages
}

TEST_F(TrainPretrain, TheRandomBackboneControlTrainsTheHeadAlone) {
    // the gates' control: two frozen runs of different lengths keep the same (initial) backbone, while the
    // suite's run, the same seed unfrozen, moved it; the head learns in both
    auto frozen_run = [&](int steps, const std::string& name) {
        TrainConfig cfg = train_config_from_yaml_file("configs/pretrain/conv64.yaml");
        cfg.model = config_from_yaml_file("configs/models/tiny.yaml");
        cfg.steps = steps, cfg.batch_size = 32, cfg.log_every = 10, cfg.warmup_steps = 20, cfg.checkpoint_every = 1000;
        PretrainOptions o;
        o.out_dir = (dir / name).string(), o.threads = 1, o.progress = false, o.eval_every = 1000, o.freeze_backbone = true;
        return run_pretraining(cfg, {(dir / "train.hdf5").string()}, {(dir / "heldout.hdf5").string()}, o);
    };
    const PretrainResult short_run = frozen_run(10, "frozen10"), long_run = frozen_run(60, "frozen60");
    EXPECT_TRUE(long_run.report["backbone_frozen"].get<bool>());
    const Checkpoint a = Checkpoint::open(short_run.checkpoint), b = Checkpoint::open(long_run.checkpoint),
                     trained = Checkpoint::open(checkpoint);
    int compared = 0, moved = 0;
    for (const auto& [name, view] : a.tensors()) {
        if (name.rfind("backbone.", 0) != 0) continue;
        const TensorView &x = a.tensor(name), &y = b.tensor(name), &z = trained.tensor(name);
        ASSERT_EQ(x.numel, y.numel) << name;
        bool same = true, differs = false;
        for (size_t i = 0; i < x.numel; ++i) same &= x.data[i] == y.data[i], differs |= x.data[i] != z.data[i];
        EXPECT_TRUE(same) << name << " moved in a frozen run";
        ++compared, moved += differs;
    }
    EXPECT_GT(compared, 10);
    EXPECT_GT(moved, compared / 2) << "the unfrozen run should have moved the backbone";
    std::vector<nlohmann::json> frozen_log;
    std::ifstream in(dir / "frozen60" / "pretrain_log.jsonl");
    for (std::string line; std::getline(in, line);) frozen_log.push_back(nlohmann::json::parse(line));
    ASSERT_EQ(frozen_log.size(), 6u);
    EXPECT_LT(frozen_log.back()["answer_loss"].get<double>(), frozen_log.front()["answer_loss"].get<double>());
}

TEST(PretrainHead, ThePointedHeadReadsTheRowItPointsAtAndThePooledOneDoesNot) {
    torch::manual_seed(3);
    const ModelConfig c = config_from_yaml_file("configs/models/tiny.yaml");
    const int64_t P = c.patches_per_camera(), d = c.d_model, n = P + 5;
    ASSERT_GE(P, 4);
    const Tensor rows = torch::randn({1, n, d}), bias = torch::zeros({1, 1, 1, n});
    const Tensor agentview = torch::randn({1, P, d});
    Tensor other = agentview.clone();
    other[0][2] = torch::randn({d});  // only token 2 differs (not by a constant, which a layer norm removes)
    auto at = [&](int64_t t) {  // a pointer certain of token t
        Tensor l = torch::full({1, P}, -1e4);
        l[0][t] = 0;
        return l;
    };
    torch::NoGradGuard no_grad;
    PretrainHead pointed(c, 19, 10, 4, AnswerFrom::pointed), pooled(c, 19, 10, 4, AnswerFrom::pooled);
    auto differ = [](const Tensor& a, const Tensor& b) { return (a - b).abs().max().item<float>() > 1e-4; };
    // pointing elsewhere, the changed row is not read; pointing at it, by either pointer, it is
    EXPECT_FALSE(differ(pointed->forward(rows, bias, agentview, at(1), at(3)), pointed->forward(rows, bias, other, at(1), at(3))));
    EXPECT_TRUE(differ(pointed->forward(rows, bias, agentview, at(2), at(3)), pointed->forward(rows, bias, other, at(2), at(3))));
    EXPECT_TRUE(differ(pointed->forward(rows, bias, agentview, at(1), at(2)), pointed->forward(rows, bias, other, at(1), at(2))));
    // where it points matters by itself: the same rows everywhere, pointed at two places
    const Tensor same = torch::randn({1, 1, d}).expand({1, P, d}).contiguous();
    EXPECT_TRUE(differ(pointed->forward(rows, bias, same, at(0), at(3)), pointed->forward(rows, bias, same, at(P - 1), at(3))));
    // the pooled head answers from the pooled rows alone
    EXPECT_FALSE(differ(pooled->forward(rows, bias, agentview, at(2), at(2)), pooled->forward(rows, bias, other, at(1), at(3))));
    EXPECT_THROW(answer_from_name("nearest"), Error);
}

TEST_F(TrainPretrain, RefusesWhatIsNotPretrainData) {
    TrainConfig cfg = train_config_from_yaml_file("configs/pretrain/conv64.yaml");
    cfg.model = config_from_yaml_file("configs/models/tiny.yaml");
    PretrainOptions o;
    o.out_dir = (dir / "bad").string(), o.threads = 1, o.progress = false;
    std::ofstream(dir / "junk.hdf5") << "not hdf5";
    try {
        run_pretraining(cfg, {(dir / "junk.hdf5").string()}, {(dir / "heldout.hdf5").string()}, o);
        FAIL() << "junk accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("not a pretrain-data file"), std::string::npos) << e.what();
    }
    // the pointed head refuses data whose questions point at no referent (files of an older generator)
    {
        H5::H5File f((dir / "train.hdf5").string(), H5F_ACC_RDONLY);
        const H5::DataSet q = f.openDataSet("questions");
        hsize_t n = 0;
        q.getSpace().getSimpleExtentDims(&n);
        std::string js(size_t(n), '\0');
        q.read(js.data(), H5::PredType::NATIVE_UINT8);
        auto questions = nlohmann::json::parse(js);
        for (auto& x : questions)
            if (x["answer"].get<int>() >= 0) x["point"] = {-1.f, -1.f}, x["point_b"] = {-1.f, -1.f};
        fs::copy_file(dir / "train.hdf5", dir / "old.hdf5", fs::copy_options::overwrite_existing);
        H5::H5File g((dir / "old.hdf5").string(), H5F_ACC_RDWR);
        g.unlink("questions");
        const std::string text = questions.dump();
        const hsize_t len = text.size();
        H5::DataSpace space(1, &len);
        g.createDataSet("questions", H5::PredType::NATIVE_UINT8, space).write(text.data(), H5::PredType::NATIVE_UINT8);
    }
    PretrainOptions pointed = o;
    pointed.answer_from = AnswerFrom::pointed, pointed.stop_after = 1;  // accepted by mistake, it returns soon
    try {
        run_pretraining(cfg, {(dir / "old.hdf5").string()}, {(dir / "heldout.hdf5").string()}, pointed);
        FAIL() << "data without referents accepted by the pointed head";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("regenerate"), std::string::npos) << e.what();
    }
    // a config whose one stage never reads the images cannot pretrain vision
    TrainConfig blind = cfg;
    blind.stages[0].conditioning = Conditioning::language_state;
    EXPECT_THROW(run_pretraining(blind, {(dir / "train.hdf5").string()}, {(dir / "heldout.hdf5").string()}, o), Error);
}

}  // namespace
