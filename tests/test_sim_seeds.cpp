// test_sim_seeds: the seed registry reads the committed configs/eval/seeds.json, warns for a spent report seed
// only, and refuses a bad file with an error that names the file and what is wrong.
#include "seeds.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <filesystem>
#include <fstream>

namespace {

using namespace lit::sim;
using nlohmann::json;

json registry() {
    return json::parse(R"j({
      "format": "lit-sim seed registry v1",
      "sets": [
        {"name": "decision", "kind": "decision", "seeds": [0, 1]},
        {"name": "old report", "kind": "report", "seeds": [201, 202],
         "spent": {"date": "2026-12-24", "reported": "85.0% (272/320)"}},
        {"name": "new report", "kind": "report", "seeds": [203]}
      ]})j");
}

// the error parse() gives for j, "" when it parses
std::string error_of(const json& j) {
    try {
        SeedRegistry::parse(j, "test.json");
    } catch (const std::runtime_error& e) {
        return e.what();
    }
    return "";
}

TEST(SimSeeds, TheCommittedRegistryNamesTheSetsTheProtocolsUse) {
    // tests run in the source tree (tests/CMakeLists.txt)
    const SeedRegistry r = SeedRegistry::load("configs/eval/seeds.json");
    ASSERT_NE(r.find(0), nullptr);
    EXPECT_EQ(r.find(0)->kind, "decision");
    EXPECT_EQ(r.find(0), r.find(1));
    EXPECT_EQ(r.find(2)->kind, "report");
    for (uint64_t s : {201, 202, 203, 204, 301, 302}) ASSERT_NE(r.find(s), nullptr) << s;
    EXPECT_EQ(r.find(201), r.find(202));
    EXPECT_NE(r.find(201), r.find(203));
    EXPECT_EQ(r.find(203), r.find(204));
    EXPECT_EQ(r.find(301)->name, "issue-40 bf16");
    EXPECT_TRUE(r.find(201)->spent());    // today's default re-stated on it, once
    EXPECT_FALSE(r.find(203)->spent());  // issue 39's new default's, not used yet
    EXPECT_EQ(r.warnings(202).size(), 1u);
    EXPECT_TRUE(r.warnings(0).empty());
    EXPECT_EQ(r.find(7), nullptr);
}

TEST(SimSeeds, OnlyASpentReportSeedWarns) {
    const SeedRegistry r = SeedRegistry::parse(registry(), "test.json");
    ASSERT_EQ(r.sets().size(), 3u);
    EXPECT_TRUE(r.find(202)->spent());
    EXPECT_EQ(*r.find(202)->spent_date, "2026-12-24");
    for (uint64_t s : {0, 1, 203, 9}) EXPECT_TRUE(r.warnings(s).empty()) << s;
    const auto w = r.warnings(202);
    ASSERT_EQ(w.size(), 1u);
    for (const char* part : {"seed 202", "\"old report\"", "spent 2026-12-24", "85.0% (272/320)", "test.json"})
        EXPECT_NE(w[0].find(part), std::string::npos) << part << " in " << w[0];
    // notes: an unspent report seed is to be marked after use; a seed in no set is said to be one
    EXPECT_TRUE(r.notes(0).empty());
    ASSERT_EQ(r.notes(203).size(), 1u);
    EXPECT_NE(r.notes(203)[0].find("mark the set spent"), std::string::npos);
    ASSERT_EQ(r.notes(9).size(), 1u);
    EXPECT_NE(r.notes(9)[0].find("in no set"), std::string::npos);
}

TEST(SimSeeds, ABadRegistryIsRefusedWithWhatIsWrong) {
    EXPECT_EQ(error_of(registry()), "");
    const auto with = [](auto edit) {
        json j = registry();
        edit(j);
        return error_of(j);
    };
    const std::vector<std::pair<std::string, std::string>> cases = {
        {with([](json& j) { j["format"] = "v0"; }), "\"format\" must be"},
        {with([](json& j) { j.erase("sets"); }), "no list \"sets\""},
        {with([](json& j) { j["sets"][0]["kind"] = "choice"; }), "kind \"choice\" is neither"},
        {with([](json& j) { j["sets"][0].erase("name"); }), "set 0: no \"name\""},
        {with([](json& j) { j["sets"][0]["seeds"] = json::array(); }), "non-empty list of seeds"},
        {with([](json& j) { j["sets"][0]["seeds"] = {0, -1}; }), "seed -1 is not a non-negative integer"},
        {with([](json& j) { j["sets"][0]["seeds"] = {0, "1"}; }), "seed \"1\" is not a non-negative integer"},
        {with([](json& j) { j["sets"][2]["seeds"] = {203, 1}; }), "seed 1 is in more than one set"},
        {with([](json& j) { j["sets"][2]["name"] = "decision"; }), "two sets are named \"decision\""},
        {with([](json& j) { j["sets"][0]["spent"] = {{"date", "2026-12-24"}, {"reported", "x"}}; }),
         "only a report set can be spent"},
        {with([](json& j) { j["sets"][1]["spent"].erase("reported"); }), "spent: no \"reported\""},
        {with([](json& j) { j["sets"][1]["spent"]["date"] = "24.12.2026"; }), "is not YYYY-MM-DD"},
    };
    for (const auto& [error, expected] : cases) {
        EXPECT_NE(error.find(expected), std::string::npos) << "expected \"" << expected << "\", got \"" << error << "\"";
        EXPECT_NE(error.find("seed registry test.json"), std::string::npos) << error;
    }
}

TEST(SimSeeds, AFileThatIsMissingOrNotJsonIsNamed) {
    const auto path = std::filesystem::temp_directory_path() / ("lit_seeds_" + std::to_string(::getpid()) + ".json");
    const auto error = [&] {
        try {
            SeedRegistry::load(path.string());
        } catch (const std::runtime_error& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_NE(error().find("cannot read it"), std::string::npos) << error();
    std::ofstream(path) << "{\"format\": ";  // cut short
    EXPECT_NE(error().find("not JSON"), std::string::npos) << error();
    EXPECT_NE(error().find(path.string()), std::string::npos) << error();
    std::ofstream(path) << registry().dump();
    EXPECT_EQ(error(), "");
    std::filesystem::remove(path);
}

}  // namespace
