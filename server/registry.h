// registry.h - the models a server hosts: name -> the current version of its policy, swapped atomically.
// Loading happens off the hot path (control thread); readers take a shared_ptr and keep the version they
// got for as long as they use it, so a swap never disturbs a batch in flight.
#pragma once

#include "lit/policy.h"
#include "lit/wire.h"

#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace lit::server {

struct Model {
    std::string name;
    std::string version;  // content hash of the checkpoint file
    std::string path;
    std::shared_ptr<const Policy> policy;
    msg::ModelInfo info;  // what clients see in the metadata
    std::chrono::system_clock::time_point loaded_at;
};

using lit::content_hash;  // the model version clients see (lit/checkpoint.h)

// model names are used in file names and logs: 1-64 of [A-Za-z0-9_.-], not starting with '.', no '..'.
// Empty when fine, else the problem.
std::string model_name_problem(const std::string& name);

// p lies strictly below root, compared component by component (pass canonical paths).
bool path_inside(const std::filesystem::path& root, const std::filesystem::path& p);

// the canonical path of path (a relative one is taken from the repository) when it resolves, every symlink
// followed, to a file inside the repository; throws lit::Error saying why not. Open the path it returns.
std::string path_in_repository(const std::string& repository, const std::string& path);

class Registry {
public:
    // bounds on a checkpoint, checked before it is read or hashed; copied: files rewritten in place later cannot
    // change or crash what is served (lit/checkpoint.h)
    explicit Registry(CheckpointLimits limits = {}, CheckpointStorage storage = CheckpointStorage::copied)
        : limits_(limits), storage_(storage) {}
    // "" names the default model. Null when unknown.
    std::shared_ptr<const Model> get(const std::string& name) const;
    // loads and validates path, then replaces the model atomically. Throws lit::Error and keeps the old one.
    std::shared_ptr<const Model> load(const std::string& name, const std::string& path);
    bool unload(const std::string& name);
    std::vector<std::shared_ptr<const Model>> list() const;
    std::vector<msg::ModelInfo> infos() const;
    std::vector<std::string> names() const;
    // told of every load, swap, refusal and unload, after the registry changed (no lock held); set before use
    enum class Event { loaded, swapped, refused, unloaded };
    using Observer = std::function<void(const std::string& name, Event event, const std::string& version)>;
    void observe(Observer observer) { observer_ = std::move(observer); }
    void set_default(const std::string& name);
    std::string default_name() const;  // the configured default, else the first model by name

    // loads every <name>.safetensors in dir that is new or whose file changed (size or mtime, then content).
    // a symlink is followed only when its target is inside dir (path_in_repository); others are refused.
    struct ScanResult {
        std::vector<std::string> loaded;
        std::vector<std::string> errors;
    };
    ScanResult scan(const std::string& dir);

private:
    std::string list_problem_;  // the last scan's listing error, reported once
    const CheckpointLimits limits_;
    const CheckpointStorage storage_;
    mutable std::mutex mutex_;
    std::map<std::string, std::shared_ptr<const Model>> models_;
    std::string default_;
    using Stamp = std::pair<std::filesystem::file_time_type, uintmax_t>;  // mtime, size
    std::map<std::string, Stamp> seen_;  // scan() only (control thread)
    Observer observer_;
    void tell(const std::string& name, Event e, const std::string& version) const {
        if (observer_) observer_(name, e, version);
    }
};

}  // namespace lit::server
