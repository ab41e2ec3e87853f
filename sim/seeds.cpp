#include "seeds.h"

#include <fstream>
#include <regex>
#include <set>
#include <stdexcept>

namespace lit::sim {

using nlohmann::json;

namespace {

constexpr const char* registry_format = "lit-sim seed registry v1";

std::string string_field(const json& j, const char* key, const std::string& where) {
    if (!j.contains(key)) throw std::runtime_error(where + ": no \"" + key + "\"");
    if (!j[key].is_string() || j[key].get<std::string>().empty())
        throw std::runtime_error(where + ": \"" + key + "\" must be a non-empty string");
    return j[key].get<std::string>();
}

SeedSet parse_set(const json& j, const std::string& where) {
    if (!j.is_object()) throw std::runtime_error(where + ": a set must be an object");
    SeedSet s;
    s.name = string_field(j, "name", where);
    const std::string here = where + " (" + s.name + ")";
    s.kind = string_field(j, "kind", here);
    if (s.kind != "decision" && s.kind != "report")
        throw std::runtime_error(here + ": kind \"" + s.kind + "\" is neither \"decision\" nor \"report\"");
    if (!j.contains("seeds") || !j["seeds"].is_array() || j["seeds"].empty())
        throw std::runtime_error(here + ": \"seeds\" must be a non-empty list of seeds");
    for (const json& v : j["seeds"]) {
        if (!v.is_number_integer() || (!v.is_number_unsigned() && v.get<int64_t>() < 0)) throw std::runtime_error(here + ": seed " + v.dump() + " is not a non-negative integer");
        s.seeds.push_back(v.get<uint64_t>());
    }
    s.use = j.value("use", std::string());
    if (j.contains("spent")) {
        // a decision set is chosen on for ever: only a report set is spent
        if (s.kind != "report") throw std::runtime_error(here + ": only a report set can be spent");
        const json& sp = j["spent"];
        if (!sp.is_object()) throw std::runtime_error(here + ": \"spent\" must be {\"date\": ..., \"reported\": ...}");
        s.spent_date = string_field(sp, "date", here + " spent");
        if (!std::regex_match(*s.spent_date, std::regex(R"(\d{4}-\d{2}-\d{2})")))
            throw std::runtime_error(here + ": spent date \"" + *s.spent_date + "\" is not YYYY-MM-DD");
        s.spent_reported = string_field(sp, "reported", here + " spent");
    }
    return s;
}

}  // namespace

SeedRegistry SeedRegistry::load(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("seed registry " + path + ": cannot read it");
    json j;
    try {
        j = json::parse(in);
    } catch (const json::parse_error& e) {
        throw std::runtime_error("seed registry " + path + ": not JSON (" + e.what() + ")");
    }
    return parse(j, path);
}

SeedRegistry SeedRegistry::parse(const json& j, const std::string& source) {
    const std::string where = "seed registry " + source;
    if (!j.is_object() || j.value("format", std::string()) != registry_format)
        throw std::runtime_error(where + ": \"format\" must be \"" + registry_format + "\"");
    if (!j.contains("sets") || !j["sets"].is_array()) throw std::runtime_error(where + ": no list \"sets\"");
    SeedRegistry r;
    r.source_ = source;
    std::set<std::string> names;
    std::set<uint64_t> seen;
    for (size_t i = 0; i < j["sets"].size(); ++i) {
        SeedSet s = parse_set(j["sets"][i], where + ", set " + std::to_string(i));
        if (!names.insert(s.name).second) throw std::runtime_error(where + ": two sets are named \"" + s.name + "\"");
        // a seed in two sets could be decided on and reported at once
        for (uint64_t seed : s.seeds)
            if (!seen.insert(seed).second)
                throw std::runtime_error(where + ": seed " + std::to_string(seed) + " is in more than one set");
        r.sets_.push_back(std::move(s));
    }
    return r;
}

const SeedSet* SeedRegistry::find(uint64_t seed) const {
    for (const SeedSet& s : sets_)
        for (uint64_t v : s.seeds)
            if (v == seed) return &s;
    return nullptr;
}

std::vector<std::string> SeedRegistry::warnings(uint64_t seed) const {
    const SeedSet* s = find(seed);
    if (!s || !s->spent()) return {};
    return {"seed " + std::to_string(seed) + " belongs to report set \"" + s->name + "\", spent " + *s->spent_date +
            " (reported: " + *s->spent_reported + "); evaluated again, its figure is no longer a report figure (" +
            source_ + ")"};
}

std::vector<std::string> SeedRegistry::notes(uint64_t seed) const {
    const SeedSet* s = find(seed);
    if (!s) return {"seed " + std::to_string(seed) + " is in no set of " + source_};
    if (s->kind == "report" && !s->spent())
        return {"seed " + std::to_string(seed) + " belongs to report set \"" + s->name +
                "\": evaluate it once, then mark the set spent in " + source_};
    return {};
}

}  // namespace lit::sim
