// registry.h - the models a server hosts: name -> the current version of its policy, swapped atomically (which
// files may be served, and scanning a folder of them: repository.h).
// Loading happens off the hot path (control thread); readers take a shared_ptr and keep the version they
// got for as long as they use it, so a swap never disturbs a batch in flight.
#pragma once

#include "backend.h"

#include "lit/policy.h"
#include "lit/wire.h"

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace lit::server {

struct Model {
    std::string name;
    std::string version;  // content hash of the file's bytes as loaded
    std::string path;
    std::shared_ptr<const Backend> backend;  // lit or torchscript, from the file (backend.h)
    msg::ModelInfo info;  // what clients see in the metadata
    std::chrono::system_clock::time_point loaded_at;
};

using lit::content_hash;  // the model version clients see (lit/checkpoint.h)

// how each model's products run (lit/config.h Precision): one for all, and overrides by model name
struct ModelPrecisions {
    Precision all = Precision::fp32;
    std::map<std::string, Precision> by_name;
    Precision of(const std::string& name) const {
        auto it = by_name.find(name);
        return it == by_name.end() ? all : it->second;
    }
};

class Registry {
public:
    // bounds on a model file, checked before it is read or hashed; copied: files rewritten in place later cannot
    // change or crash what is served (lit/checkpoint.h); each name loads at its precision (a bf16 model that this
    // build or CPU cannot run is refused like a bad checkpoint). Each file is loaded by the backend its kind names
    // (backend.h: a LIT checkpoint or a TorchScript archive).
    explicit Registry(CheckpointLimits limits = {}, CheckpointStorage storage = CheckpointStorage::copied,
                      ModelPrecisions precisions = {})
        : limits_(limits), storage_(storage), precisions_(std::move(precisions)) {}
    // "" names the default model. Null when unknown.
    std::shared_ptr<const Model> get(const std::string& name) const;
    // loads and validates path, then replaces the model atomically. Throws lit::Error and keeps the old one.
    std::shared_ptr<const Model> load(const std::string& name, const std::string& path);
    bool unload(const std::string& name);
    // the file name was last loaded from, kept after an unload so that the model can be loaded again; "" if never
    std::string file_of(const std::string& name) const;
    std::vector<std::shared_ptr<const Model>> list() const;
    std::vector<msg::ModelInfo> infos() const;
    std::vector<std::string> names() const;
    // told of every load, swap, refusal and unload, after the registry changed (no lock held); set before use
    enum class Event { loaded, swapped, refused, unloaded };
    using Observer = std::function<void(const std::string& name, Event event, const std::string& version)>;
    void observe(Observer observer) { observer_ = std::move(observer); }
    void set_default(const std::string& name);
    std::string default_name() const;  // the configured default, else the first model by name

private:
    const CheckpointLimits limits_;
    const CheckpointStorage storage_;
    const ModelPrecisions precisions_;
    mutable std::mutex mutex_;
    std::map<std::string, std::shared_ptr<const Model>> models_;
    std::map<std::string, std::string> files_;  // name -> its last file, unloaded models included
    std::string default_;
    Observer observer_;
    void tell(const std::string& name, Event e, const std::string& version) const {
        if (observer_) observer_(name, e, version);
    }
};

}  // namespace lit::server
