// cli.h - what every lit-serve command-line tool shares, which CLI11 2.1 does not do: every message starts with the
// tool's name; an unknown flag is refused with the closest real ones ("--images" -> "did you mean --image?"), and a
// mistyped subcommand with the closest one and the list of all ("lsit" -> "did you mean list? subcommands: ...").
//
//   CLI::App app{"lit-infer: ..."};
//   ... add options ...
//   LIT_CLI_PARSE(app, argc, argv);   // instead of CLI11_PARSE
#pragma once

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace lit::cli {

// Levenshtein distance: insertions, deletions and substitutions.
inline size_t edit_distance(const std::string& a, const std::string& b) {
    std::vector<size_t> row(b.size() + 1);
    for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
    for (size_t i = 1; i <= a.size(); ++i) {
        size_t diagonal = row[0];
        row[0] = i;
        for (size_t j = 1; j <= b.size(); ++j) {
            const size_t up = row[j];
            row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] != b[j - 1])});
            diagonal = up;
        }
    }
    return row[b.size()];
}

// the long flags of an app and of all its subcommands, as "--name".
inline std::vector<std::string> known_flags(const CLI::App& app) {
    std::vector<std::string> flags;
    for (const CLI::Option* o : app.get_options())
        for (const auto& n : o->get_lnames()) flags.push_back("--" + n);
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
        const auto more = known_flags(*sub);
        flags.insert(flags.end(), more.begin(), more.end());
    }
    return flags;
}

// the names closest to a mistyped one (a flag, a subcommand): those it is a prefix of ("--duration" of
// "--duration-s"), else those within an edit distance of a third of its length (at least 2).
inline std::vector<std::string> closest(const std::string& name, const std::vector<std::string>& known) {
    size_t best = std::max<size_t>(2, name.size() / 3) + 2;  // scores: prefix 1, edit distance e -> e + 1
    std::vector<std::string> out;
    for (const auto& k : known) {
        const size_t d = k.rfind(name, 0) == 0 ? 1 : edit_distance(name, k) + 1;
        if (d < best) best = d, out.clear();
        if (d == best && std::find(out.begin(), out.end(), k) == out.end()) out.push_back(k);
    }
    return out;
}

// before CLI11 parses (whose missing-required-flag errors would come first): an argument "--name" or
// "--name=value" that no option of the app or its subcommands has is refused with the closest real flags.
// Returns the exit status to leave with, or -1 when every flag is known.
inline int refuse_unknown_flags(const CLI::App& app, int argc, const char* const* argv) {
    const auto known = known_flags(app);
    std::string text;
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        if (arg == "--") break;  // what follows is positional
        if (arg.size() < 3 || arg.rfind("--", 0) != 0) continue;
        const std::string name = arg.substr(0, arg.find('='));
        if (std::find(known.begin(), known.end(), name) != known.end()) continue;
        text += app.get_name() + ": unknown flag " + name;
        std::string list;
        for (const auto& n : closest(name, known)) list += (list.empty() ? "" : " or ") + n;
        text += list.empty() ? "\n" : "; did you mean " + list + "?\n";
    }
    if (text.empty()) return -1;
    std::fprintf(stderr, "%sRun with --help for more information.\n", text.c_str());
    return static_cast<int>(CLI::ExitCodes::ExtrasError);
}

// after a failed parse of an app with subcommands, none of them given: the first word left over (a mistyped
// subcommand, which CLI11 reports only as "A subcommand is required") is refused with the closest subcommands and
// the list of all. Returns the exit status to leave with, or -1 when no word was left over.
inline int refuse_unknown_subcommand(const CLI::App& app) {
    const auto subcommands = app.get_subcommands([](const CLI::App*) { return true; });
    if (subcommands.empty() || !app.get_subcommands().empty()) return -1;
    const auto left = app.remaining();
    const auto word = std::find_if(left.begin(), left.end(), [](const std::string& a) { return !a.empty() && a[0] != '-'; });
    if (word == left.end()) return -1;
    std::vector<std::string> names;
    for (const CLI::App* sub : subcommands) names.push_back(sub->get_name());
    std::string guess, all;
    for (const auto& n : closest(*word, names)) guess += (guess.empty() ? "" : " or ") + n;
    for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
    std::fprintf(stderr, "%s: unknown subcommand '%s' (subcommands: %s)%s\nRun with --help for more information.\n",
                 app.get_name().c_str(), word->c_str(), all.c_str(),
                 guess.empty() ? "" : ("; did you mean " + guess + "?").c_str());
    return static_cast<int>(CLI::ExitCodes::ExtrasError);
}

// what LIT_CLI_PARSE does: the app named after the program (its messages start "lit-admin: "), unknown flags and
// subcommands refused with suggestions, then CLI11's parse. Returns the exit status to leave with, or -1 to go on.
inline int parse(CLI::App& app, int argc, const char* const* argv) {
    app.name(std::filesystem::path(argv[0]).filename().string());
    app.failure_message([](const CLI::App* a, const CLI::Error& e) {
        return a->get_name() + ": " + CLI::FailureMessage::simple(a, e);
    });
    if (const int status = refuse_unknown_flags(app, argc, argv); status >= 0) return status;
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() != 0)
            if (const int status = refuse_unknown_subcommand(app); status >= 0) return status;
        return app.exit(e);
    }
    return -1;
}

}  // namespace lit::cli

// CLI11_PARSE, with the tool's name on every message and unknown flags and subcommands refused with suggestions
#define LIT_CLI_PARSE(app, argc, argv)                                                           \
    if (const int lit_cli_status = lit::cli::parse(app, argc, argv); lit_cli_status >= 0) return lit_cli_status
