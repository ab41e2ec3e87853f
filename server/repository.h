// repository.h - the rules of a model repository: a folder whose top-level <name>.safetensors (LIT) and <name>.pt
// (TorchScript) files are served as the models of those names. Names are checked, paths are confined to the folder (symlinks followed only inside
// it), and a scan loads what is new or changed into a Registry.
#pragma once

#include "registry.h"

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace lit::server {

// model names are used in file names and logs: 1-64 of [A-Za-z0-9_.-], not starting with '.', no '..'.
// Empty when fine, else the problem.
std::string model_name_problem(const std::string& name);

// a file the repository serves: .safetensors (LIT) or .pt (TorchScript)
bool is_model_file(const std::filesystem::path& p);

// p lies strictly below root, compared component by component (pass canonical paths).
bool path_inside(const std::filesystem::path& root, const std::filesystem::path& p);

// the canonical path of path (a relative one is taken from the repository) when it resolves, every symlink
// followed, to a file inside the repository; throws lit::Error saying why not. Open the path it returns.
std::string path_in_repository(const std::string& repository, const std::string& path);

// what a control LOAD of model `name` with `path` ("" for none) opens: the model's own file again (which may be a
// checkpoint configured outside the repository), else only a file inside the repository under the model's own
// name. own_file is the file the model was last loaded from, served now or unloaded since (Registry::file_of), or
// "". Throws lit::Error saying why not and how to do it instead, the repository named by its absolute path and,
// for a name it lacks, with the models it holds.
std::string checkpoint_to_load(const std::string& repository, const std::string& name, const std::string& own_file,
                               const std::string& path);

class Repository {
public:
    explicit Repository(std::string dir) : dir_(std::move(dir)) {}
    const std::string& dir() const { return dir_; }

    // loads every <name>.safetensors or <name>.pt that is new or whose file changed (size or mtime, then content) into the
    // registry. A broken file is reported once per state of the file; a folder that cannot be listed once until
    // that changes.
    struct ScanResult {
        std::vector<std::string> loaded;
        std::vector<std::string> errors;
    };
    ScanResult scan(Registry& registry);

private:
    const std::string dir_;
    std::string list_problem_;  // the last scan's listing error
    using Stamp = std::pair<std::filesystem::file_time_type, uintmax_t>;  // mtime, size
    std::map<std::string, Stamp> seen_;
};

}  // namespace lit::server
