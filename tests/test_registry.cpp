// test_registry: versioned models, atomic swap, refused loads, repository scan, control commands.
#include "backends/lit.h"
#include "control.h"
#include "registry.h"
#include "repository.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <fstream>
#include <set>
#include <thread>

namespace {

namespace fs = std::filesystem;
using lit::server::Registry;

const std::vector<std::string> vocab = {"<unk>", "pick", "up", "the", "red", "cube"};

lit::ModelConfig tiny() {
    lit::ModelConfig c;
    c.d_model = 32, c.n_layers = 2, c.n_heads = 2, c.mlp_ratio = 2;
    c.image_size = 16, c.patch_size = 8, c.max_lang_tokens = 8;
    c.horizon = 4, c.n_latents = 8, c.n_goal_tokens = 2, c.flow_steps = 2;
    return c;
}

// the engine behind a model the registry loaded from a LIT checkpoint
const lit::Policy& lit_of(const std::shared_ptr<const lit::server::Backend>& b) {
    return dynamic_cast<const lit::server::LitBackend&>(*b).policy();
}

class RegistryTest : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               ("lit_registry_" + std::to_string(getpid()) + "_" +
                ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    std::string ckpt(const std::string& name, uint64_t seed, const lit::ModelConfig& c = tiny()) {
        const auto p = (dir_ / (name + ".safetensors")).string();
        lit::write_random_checkpoint(p, c, vocab, seed);
        return p;
    }
    fs::path dir_;
};

TEST_F(RegistryTest, VersionIsTheContentHash) {
    Registry r;
    const auto a = r.load("a", ckpt("a", 1));
    EXPECT_EQ(a->version.size(), 16u);
    EXPECT_EQ(a->version, lit::server::content_hash(a->path));
    const auto b = r.load("b", ckpt("b", 1));
    EXPECT_EQ(a->version, b->version);  // same bytes, same version
    const auto c = r.load("c", ckpt("c", 2));
    EXPECT_NE(a->version, c->version);
    EXPECT_EQ(a->info.horizon(), 4u);
    EXPECT_EQ(a->info.cameras(), (std::vector<std::string>{"agentview", "wrist"}));
}

TEST_F(RegistryTest, EachNameLoadsAtItsPrecision) {
    lit::server::ModelPrecisions precisions;
    precisions.by_name["fast"] = lit::Precision::bf16;
    Registry r({}, lit::CheckpointStorage::copied, precisions);
    const auto path = ckpt("m", 1);
    EXPECT_EQ(lit_of(r.load("plain", path)->backend).precision(), lit::Precision::fp32);
    const std::string why = lit::precision_unavailable(lit::Precision::bf16);
    if (!why.empty()) {  // refused like a bad checkpoint, naming why
        EXPECT_THROW(r.load("fast", path), lit::Error);
        GTEST_SKIP() << why;
    }
    EXPECT_EQ(lit_of(r.load("fast", path)->backend).precision(), lit::Precision::bf16);
    EXPECT_EQ(r.get("fast")->version, r.get("plain")->version);  // the same bytes: the version is the checkpoint's
}

TEST_F(RegistryTest, SwapIsAtomicAndOldVersionStaysUsable) {
    Registry r;
    const auto v1 = r.load("m", ckpt("m", 1));
    const auto held = r.get("m");  // a batch in flight holds this
    const auto v2 = r.load("m", ckpt("m", 2));
    EXPECT_NE(v1->version, v2->version);
    EXPECT_EQ(r.get("m")->version, v2->version);
    EXPECT_EQ(held->version, v1->version);
    EXPECT_EQ(held->backend->shape().horizon, 4);  // still alive and whole
}

TEST_F(RegistryTest, ConcurrentReadersSeeOneWholeVersionOrTheOtherDuringSwaps) {
    // two checkpoints that differ in their version, their path and their model: a reader that got a mix of
    // the two (v1's hash with v2's policy, a half-built entry) would see a pair that belongs to neither
    lit::ModelConfig c2 = tiny();
    c2.horizon = 6;
    const std::string p1 = ckpt("v1", 1), p2 = ckpt("v2", 2, c2);
    Registry r;
    const std::string v1 = r.load("m", p1)->version, v2 = r.load("m", p2)->version;
    ASSERT_NE(v1, v2);
    constexpr int readers = 4;
    std::atomic<bool> stop{false};
    std::atomic<int> mixed{0};
    std::vector<std::array<std::atomic<int>, 2>> seen(readers);
    std::vector<std::thread> threads;
    for (int t = 0; t < readers; ++t)
        threads.emplace_back([&, t] {
            while (!stop) {
                const auto m = r.get("m");
                const bool is1 = m->version == v1 && m->path == p1 && m->backend->shape().horizon == 4 && m->info.horizon() == 4u;
                const bool is2 = m->version == v2 && m->path == p2 && m->backend->shape().horizon == 6 && m->info.horizon() == 6u;
                if (!is1 && !is2) ++mixed;
                ++seen[size_t(t)][is2 ? 1 : 0];
            }
        });
    // swap back and forth until every reader has seen both versions (bounded)
    auto all_saw_both = [&] {
        for (auto& s : seen)
            if (s[0] == 0 || s[1] == 0) return false;
        return true;
    };
    int swaps = 0;
    for (; swaps < 400 && !(swaps >= 20 && all_saw_both()); ++swaps) r.load("m", swaps % 2 ? p2 : p1);
    stop = true;
    for (auto& th : threads) th.join();
    EXPECT_EQ(mixed, 0);
    EXPECT_TRUE(all_saw_both()) << "after " << swaps << " swaps";
}

TEST_F(RegistryTest, FailedLoadKeepsTheOldVersion) {
    Registry r;
    const auto v1 = r.load("m", ckpt("m", 1));
    const auto bad = (dir_ / "bad.safetensors").string();
    std::ofstream(bad) << "not a checkpoint";
    EXPECT_THROW(r.load("m", bad), lit::Error);
    EXPECT_THROW(r.load("m", (dir_ / "missing.safetensors").string()), lit::Error);
    EXPECT_EQ(r.get("m")->version, v1->version);
}

// the backend comes from the file's first bytes, whatever its name; a TorchScript file that cannot load (or a build
// without LibTorch) is refused by name and the old version stays
TEST_F(RegistryTest, AZipArchiveIsReadAsTorchScriptAndAnyOtherFileAsALitCheckpoint) {
    const auto zip = (dir_ / "policy.safetensors").string();  // the name does not decide
    std::ofstream(zip, std::ios::binary) << "PK\x03\x04 not really an archive";
    EXPECT_EQ(lit::server::file_kind(zip), lit::server::FileKind::torchscript);
    const auto lit_file = ckpt("m", 1);
    EXPECT_EQ(lit::server::file_kind(lit_file), lit::server::FileKind::lit);
    const auto text = (dir_ / "model.pt").string();
    std::ofstream(text) << "PK";  // shorter than the magic
    EXPECT_EQ(lit::server::file_kind(text), lit::server::FileKind::lit);
    Registry r;
    const auto v1 = r.load("m", lit_file);
    EXPECT_STREQ(v1->backend->kind(), "lit");
    try {
        r.load("m", zip);
        FAIL() << "loaded a broken archive";
    } catch (const lit::Error& e) {
#ifdef LIT_WITH_TORCHSCRIPT
        EXPECT_NE(std::string(e.what()).find("not a loadable TorchScript archive"), std::string::npos) << e.what();
#else
        EXPECT_NE(std::string(e.what()).find("built without LibTorch (LIT_WITH_TORCH=OFF)"), std::string::npos) << e.what();
#endif
        EXPECT_EQ(std::string(e.what()).rfind(zip, 0), 0u) << "the message names the file: " << e.what();
    }
    EXPECT_EQ(r.get("m")->version, v1->version);
}

TEST_F(RegistryTest, DefaultModel) {
    Registry r;
    EXPECT_EQ(r.get(""), nullptr);
    r.load("zeta", ckpt("zeta", 1));
    r.load("alpha", ckpt("alpha", 2));
    EXPECT_EQ(r.get("")->name, "alpha");  // first by name
    r.set_default("zeta");
    EXPECT_EQ(r.get("")->name, "zeta");
    EXPECT_EQ(r.get("nope"), nullptr);
}

// <name>.pt is a model of the repository too; one name with two files is served from neither (which would win?)
TEST_F(RegistryTest, ScanServesOneFilePerNameAndSaysWhenANameHasTwo) {
    Registry r;
    ckpt("a", 1);
    std::ofstream(dir_ / "a.pt", std::ios::binary) << "PK\x03\x04";
    lit::server::Repository repository(dir_.string());
    const auto s = repository.scan(r);
    EXPECT_TRUE(s.loaded.empty());
    ASSERT_EQ(s.errors.size(), 2u);
    EXPECT_NE(s.errors[0].find("both a.safetensors and a.pt"), std::string::npos) << s.errors[0];
    EXPECT_EQ(r.get("a"), nullptr);
    fs::remove(dir_ / "a.pt");
    ckpt("a", 2);  // a new state of the file: tried again
    EXPECT_EQ(repository.scan(r).loaded, std::vector<std::string>{"a"});
}

TEST_F(RegistryTest, ScanLoadsNewAndChangedFilesAndReportsBrokenOnesOnce) {
    Registry r;
    ckpt("a", 1);
    ckpt("b", 2);
    lit::server::Repository repository(dir_.string());
    auto s = repository.scan(r);
    EXPECT_EQ(s.loaded.size(), 2u);
    EXPECT_TRUE(s.errors.empty());
    const auto a1 = r.get("a")->version;
    EXPECT_TRUE(repository.scan(r).loaded.empty());  // nothing changed

    ckpt("a", 3);  // written atomically (rename), new content
    s = repository.scan(r);
    ASSERT_EQ(s.loaded, std::vector<std::string>{"a"});
    EXPECT_NE(r.get("a")->version, a1);

    const auto a3 = r.get("a")->version;
    { std::ofstream(dir_ / "a.safetensors.tmp") << "garbage"; }
    fs::rename(dir_ / "a.safetensors.tmp", dir_ / "a.safetensors");
    s = repository.scan(r);
    EXPECT_TRUE(s.loaded.empty());
    ASSERT_EQ(s.errors.size(), 1u);
    EXPECT_EQ(r.get("a")->version, a3);  // the old version keeps serving
    EXPECT_TRUE(repository.scan(r).errors.empty());  // reported once
}

// configs/server.yaml names its repository relative to the working directory (models/repo)
TEST_F(RegistryTest, ARelativeRepositoryIsScanned) {
    fs::create_directories(dir_ / "repo");
    lit::write_random_checkpoint((dir_ / "repo" / "m.safetensors").string(), tiny(), vocab, 3);
    const fs::path here = fs::current_path();
    fs::current_path(dir_);
    Registry r;
    lit::server::Repository repository("repo");
    const auto s = repository.scan(r);
    fs::current_path(here);
    EXPECT_TRUE(s.errors.empty()) << s.errors.front();
    EXPECT_EQ(s.loaded, std::vector<std::string>{"m"});
}

TEST_F(RegistryTest, AMissingRepositoryIsReportedOnceUntilItAppears) {
    Registry r;
    const std::string missing = (dir_ / "not-yet").string();
    lit::server::Repository repository(missing);
    auto s = repository.scan(r);
    ASSERT_EQ(s.errors.size(), 1u);
    EXPECT_NE(s.errors[0].find("cannot list " + missing), std::string::npos);
    EXPECT_TRUE(repository.scan(r).errors.empty());  // the watch loop scans every second: no error per scan
    fs::create_directories(missing);
    EXPECT_TRUE(repository.scan(r).errors.empty());
    fs::remove(missing);
    EXPECT_EQ(repository.scan(r).errors.size(), 1u);  // gone again: a new problem, reported again
}

TEST_F(RegistryTest, ModelNamesAreASafeCharset) {
    using lit::server::model_name_problem;
    for (const std::string& ok : std::vector<std::string>{"tiny", "policy-v2.1_b", "A9", std::string(64, 'm')})
        EXPECT_EQ(model_name_problem(ok), "") << ok;
    for (const std::string& bad :
         std::vector<std::string>{"", "a/b", "..", ".hidden", "a..b", "a b", "x\n", "../etc", std::string(65, 'm')})
        EXPECT_NE(model_name_problem(bad), "") << bad;
    Registry r;
    EXPECT_THROW(r.load("../m", ckpt("m", 1)), lit::Error);  // the registry refuses them too (scan, --model)
}

TEST_F(RegistryTest, PathInRepositoryRefusesEverythingThatResolvesOutside) {
    using lit::server::path_in_repository;
    const fs::path repo = dir_ / "repo";
    fs::create_directories(repo / "sub");
    fs::create_directories(dir_ / "repo-old");
    lit::write_random_checkpoint((repo / "a.safetensors").string(), tiny(), vocab, 1);
    const auto outside = ckpt("out", 2), sibling = (dir_ / "repo-old" / "x.safetensors").string();
    fs::copy_file(outside, sibling);
    fs::create_symlink("../out.safetensors", repo / "escape.safetensors");
    fs::create_symlink("a.safetensors", repo / "alias.safetensors");
    fs::create_symlink(dir_, repo / "sub" / "up");  // a directory link out
    const std::string a = fs::canonical(repo / "a.safetensors").string();

    EXPECT_EQ(path_in_repository(repo.string(), "a.safetensors"), a);  // relative: from the repository
    EXPECT_EQ(path_in_repository(repo.string(), (repo / "a.safetensors").string()), a);
    EXPECT_EQ(path_in_repository(repo.string(), "sub/../a.safetensors"), a);
    EXPECT_EQ(path_in_repository(repo.string(), "alias.safetensors"), a);  // a link inside: its target is opened
    auto refused = [&](const std::string& repository, const std::string& path, const std::string& words) {
        try {
            path_in_repository(repository, path);
            ADD_FAILURE() << path << " was accepted";
        } catch (const lit::Error& e) {
            EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
        }
    };
    refused(repo.string(), "../out.safetensors", "outside the repository");
    refused(repo.string(), outside, "outside the repository");
    refused(repo.string(), sibling, "outside the repository");  // a shared name prefix is not containment
    refused(repo.string(), "escape.safetensors", "outside the repository");
    refused(repo.string(), "sub/up/out.safetensors", "outside the repository");
    refused(repo.string(), "/etc/passwd", "outside the repository");
    refused(repo.string(), "missing.safetensors", "cannot resolve");
    refused(repo.string(), "sub", "not a regular file");
    refused(repo.string(), ".", "outside the repository");  // the repository itself is no file in it
    refused("", a, "no model repository");
}

TEST_F(RegistryTest, ControlLoadsOnlyFromTheRepository) {
    const fs::path repo = dir_ / "repo";
    fs::create_directories(repo);
    const auto configured = ckpt("configured", 1), outside = ckpt("outside", 2);
    lit::write_random_checkpoint((repo / "m.safetensors").string(), tiny(), vocab, 3);
    fs::create_directories(repo / "versions");
    lit::write_random_checkpoint((repo / "versions" / "n-2.safetensors").string(), tiny(), vocab, 4);
    fs::create_symlink(outside, repo / "link.safetensors");
    auto load = [](Registry& r, const std::string& repository, const std::string& model, const std::string& path) {
        lit::msg::ControlRequest c;
        c.client_id("admin"), c.op(lit::msg::LOAD), c.model(model), c.path(path);
        bool changed = false;
        const auto reply = lit::server::handle_control(r, repository, c, changed);
        EXPECT_EQ(changed, reply.status() == lit::msg::OK);
        return reply;
    };
    for (const std::string& repository : std::vector<std::string>{repo.string(), ""}) {
        SCOPED_TRACE("repository '" + repository + "'");
        Registry r;
        const auto v1 = r.load("configured", configured)->version;  // an operator's --model, outside the repository
        for (const auto& [model, path] : std::vector<std::pair<std::string, std::string>>{
                 {"configured", outside}, {"configured", "../outside.safetensors"}, {"configured", "link.safetensors"},
                 {"configured", "/etc/passwd"}, {"../configured", ""}, {"", "m.safetensors"}, {"a/b", "m.safetensors"}}) {
            const auto reply = load(r, repository, model, path);
            EXPECT_EQ(reply.status(), lit::msg::INVALID_ARGUMENT) << model << " " << path;
            // said only where one serves: ../configured, "" and a/b are no model's names
            EXPECT_EQ(reply.message().find("old version keeps serving") != std::string::npos, model == "configured")
                << reply.message();
            EXPECT_EQ(r.get("configured")->version, v1);
        }
        // its own file stays reloadable, by no path or by that path, and after an unload too
        EXPECT_EQ(load(r, repository, "configured", "").status(), lit::msg::OK);
        EXPECT_EQ(load(r, repository, "configured", configured).status(), lit::msg::OK);
        ASSERT_TRUE(r.unload("configured"));
        EXPECT_EQ(load(r, repository, "configured", "").status(), lit::msg::OK);
        // a new model: only from inside the repository
        EXPECT_EQ(load(r, repository, "m", "").status(), repository.empty() ? lit::msg::INVALID_ARGUMENT : lit::msg::OK);
        // another model's file is not loaded under this name (it would be served twice); a file the repository
        // does not serve as a model (in a subfolder) may be loaded under any name
        const auto twice = load(r, repository, "n", "m.safetensors");
        EXPECT_EQ(twice.status(), lit::msg::INVALID_ARGUMENT);
        if (!repository.empty()) {
            EXPECT_NE(twice.message().find("served by the repository as model 'm'"), std::string::npos)
                << twice.message();
        }
        EXPECT_EQ(load(r, repository, "n", "versions/n-2.safetensors").status(),
                  repository.empty() ? lit::msg::INVALID_ARGUMENT : lit::msg::OK);
        // a refusal of a file outside says how to bring it in
        if (!repository.empty()) {
            EXPECT_NE(load(r, repository, "n", outside).message().find("copy it in under the model's name first"),
                      std::string::npos);
        }
    }
}

TEST_F(RegistryTest, ScanServesNoSymlinkOutOfTheRepository) {
    const fs::path repo = dir_ / "repo";
    fs::create_directories(repo);
    const auto outside = ckpt("outside", 1);
    lit::write_random_checkpoint((repo / "a.safetensors").string(), tiny(), vocab, 2);
    fs::create_symlink(outside, repo / "escape.safetensors");
    fs::create_symlink("a.safetensors", repo / "alias.safetensors");
    Registry r;
    lit::server::Repository repository(repo.string());
    const auto s = repository.scan(r);
    EXPECT_EQ(std::set<std::string>(s.loaded.begin(), s.loaded.end()), (std::set<std::string>{"a", "alias"}));
    ASSERT_EQ(s.errors.size(), 1u);
    EXPECT_NE(s.errors[0].find("outside the repository"), std::string::npos) << s.errors[0];
    EXPECT_EQ(r.get("escape"), nullptr);
    EXPECT_EQ(r.get("alias")->path, fs::canonical(repo / "a.safetensors").string());
}

TEST_F(RegistryTest, ControlCommands) {
    Registry r;
    r.load("m", ckpt("m", 1));
    bool changed = false;
    lit::msg::ControlRequest c;
    c.client_id("admin");
    c.request_id(5);
    c.op(lit::msg::LIST);
    auto reply = lit::server::handle_control(r, dir_.string(), c, changed);
    EXPECT_EQ(reply.status(), lit::msg::OK);
    EXPECT_EQ(reply.request_id(), 5u);
    EXPECT_FALSE(changed);
    ASSERT_EQ(reply.models().size(), 1u);
    const auto v1 = reply.models()[0].version();

    const auto other = (dir_ / "other.bin").string();
    lit::write_random_checkpoint(other, tiny(), vocab, 9);
    c.op(lit::msg::LOAD), c.model("m"), c.path(other);
    reply = lit::server::handle_control(r, dir_.string(), c, changed);
    EXPECT_EQ(reply.status(), lit::msg::OK) << reply.message();
    EXPECT_TRUE(changed);
    EXPECT_NE(r.get("m")->version, v1);

    std::ofstream((dir_ / "broken.safetensors").string()) << "xx";
    c.path((dir_ / "broken.safetensors").string());
    reply = lit::server::handle_control(r, dir_.string(), c, changed);
    EXPECT_EQ(reply.status(), lit::msg::INVALID_ARGUMENT);
    EXPECT_NE(reply.message().find("old version keeps serving"), std::string::npos);
    EXPECT_FALSE(changed);

    c.op(lit::msg::LOAD), c.model("fresh"), c.path("");  // from the repository by name
    lit::write_random_checkpoint((dir_ / "fresh.safetensors").string(), tiny(), vocab, 4);
    reply = lit::server::handle_control(r, dir_.string(), c, changed);
    EXPECT_EQ(reply.status(), lit::msg::OK) << reply.message();
    EXPECT_EQ(reply.models().size(), 2u);

    c.op(lit::msg::UNLOAD), c.model("m");
    EXPECT_EQ(lit::server::handle_control(r, dir_.string(), c, changed).status(), lit::msg::OK);
    EXPECT_EQ(r.get("m"), nullptr);
    EXPECT_EQ(lit::server::handle_control(r, dir_.string(), c, changed).status(), lit::msg::UNKNOWN_MODEL);
}

// a resent command (same client and request id) gets its first reply again and runs nothing: a resent unload
// does not answer UNKNOWN_MODEL, a resent load does not load the file again; another id runs again
TEST_F(RegistryTest, TheControllerAnswersAResentCommandFromItsFirstReply) {
    Registry r;
    lit::server::Controller controller(r, dir_.string(), false);
    ckpt("m", 1);
    EXPECT_TRUE(controller.load_repository());
    lit::msg::ControlRequest c;
    c.client_id("admin"), c.request_id(1), c.op(lit::msg::UNLOAD), c.model("m");
    bool changed = false;
    const auto first = controller.run(c, changed);
    EXPECT_EQ(first.status(), lit::msg::OK);
    EXPECT_TRUE(changed);
    ckpt("m", 2);
    EXPECT_FALSE(controller.watch());  // watching is off: the new file is not picked up
    const auto again = controller.run(c, changed);
    EXPECT_FALSE(changed);
    EXPECT_EQ(again.status(), lit::msg::OK);
    EXPECT_EQ(again.message(), first.message());
    c.request_id(2);  // a new command: runs, and m is gone
    EXPECT_EQ(controller.run(c, changed).status(), lit::msg::UNKNOWN_MODEL);

    c.request_id(3), c.op(lit::msg::LOAD), c.path("");
    const auto loaded = controller.run(c, changed);
    ASSERT_EQ(loaded.status(), lit::msg::OK) << loaded.message();
    const auto version = r.get("m")->version;
    ckpt("m", 3);
    EXPECT_EQ(controller.run(c, changed).message(), loaded.message());  // resent: not loaded again
    EXPECT_EQ(r.get("m")->version, version);
}

}  // namespace
