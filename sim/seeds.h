// seeds.h - the registry of evaluation seeds (configs/eval/seeds.json): which `--seed` values are the decision
// set, chosen on as often as one likes, and which are report sets, evaluated once for a shipped policy's figure
// and then marked spent. An evaluation asks it what to warn about before it runs.
//
//   SeedRegistry reg = SeedRegistry::load("configs/eval/seeds.json");  // a bad file: std::runtime_error naming it
//   for (const std::string& w : reg.warnings(201)) std::fprintf(stderr, "warning: %s\n", w.c_str());
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace lit::sim {

struct SeedSet {
    std::string name, kind;  // kind: "decision" or "report"
    std::vector<uint64_t> seeds;
    std::string use;
    std::optional<std::string> spent_date, spent_reported;  // a report set once its figure is reported
    bool spent() const { return spent_date.has_value(); }
};

class SeedRegistry {
public:
    static SeedRegistry load(const std::string& path);
    // source names the file in errors
    static SeedRegistry parse(const nlohmann::json& j, const std::string& source);

    const std::vector<SeedSet>& sets() const { return sets_; }
    const SeedSet* find(uint64_t seed) const;  // nullptr: in no set
    // what an evaluation of `seed` must say: a spent report seed evaluated again (empty when there is nothing)
    std::vector<std::string> warnings(uint64_t seed) const;
    // what it may say besides: an unspent report seed to mark after reporting, a seed in no set
    std::vector<std::string> notes(uint64_t seed) const;

private:
    std::string source_;
    std::vector<SeedSet> sets_;
};

}  // namespace lit::sim
