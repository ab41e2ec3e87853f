// distributed.cpp - c10d rendezvous and gradient averaging (distributed.h).
#include "distributed.h"

#include "lit/config.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <chrono>
#include <cstdlib>

namespace lit::train {

std::pair<std::string, uint16_t> parse_master(const std::string& master) {
    const auto colon = master.rfind(':');
    if (colon == std::string::npos || colon == 0) throw Error("--master '" + master + "': expected HOST:PORT");
    int port = 0;
    try {
        size_t used = 0;
        port = std::stoi(master.substr(colon + 1), &used);
        if (used != master.size() - colon - 1) port = -1;
    } catch (const std::exception&) {
        port = -1;
    }
    if (port <= 0 || port > 65535) throw Error("--master '" + master + "': the port must be in 1..65535");
    return {master.substr(0, colon), uint16_t(port)};
}

DataParallel::DataParallel(int world_size, int rank, const std::string& master) : world_(world_size), rank_(rank) {
    if (world_size < 1 || rank < 0 || rank >= world_size)
        throw Error("rank " + std::to_string(rank) + " is outside a world of " + std::to_string(world_size));
    const auto [host, port] = parse_master(master);
    try {
        c10d::TCPStoreOptions so;
        so.port = port;
        so.isServer = rank == 0;
        so.numWorkers = world_size;
        so.waitWorkers = true;
        so.timeout = std::chrono::seconds(120);
        store_ = c10::make_intrusive<c10d::TCPStore>(host, so);
        auto opts = c10d::ProcessGroupGloo::Options::create(std::chrono::seconds(600));
        // the ranks talk over loopback when the master is local, else over GLOO_SOCKET_IFNAME's interface (as
        // PyTorch's own launcher reads it) or the one this host's name resolves to
        const char* ifname = std::getenv("GLOO_SOCKET_IFNAME");
        opts->devices.push_back(ifname && *ifname ? c10d::ProcessGroupGloo::createDeviceForInterface(ifname)
                                : host == "127.0.0.1" || host == "localhost"
                                    ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                    : c10d::ProcessGroupGloo::createDefaultDevice());
        opts->threads = 1;  // one collective at a time; the cores belong to the training step
        group_ = c10::make_intrusive<c10d::ProcessGroupGloo>(store_, rank, world_size, opts);
    } catch (const std::exception& e) {
        throw Error("rendezvous at " + master + " (rank " + std::to_string(rank) + " of " + std::to_string(world_size) +
                    ") failed: " + e.what());
    }
}

DataParallel::~DataParallel() = default;

void DataParallel::average(const std::vector<torch::Tensor>& tensors, size_t bucket_bytes) {
    if (world_ == 1) return;
    size_t i = 0;
    while (i < tensors.size()) {
        // one bucket: consecutive tensors up to bucket_bytes (at least one), flattened into one CPU buffer
        size_t j = i, bytes = 0;
        while (j < tensors.size() && (j == i || bytes + size_t(tensors[j].numel()) * 4 <= bucket_bytes))
            bytes += size_t(tensors[j++].numel()) * 4;
        std::vector<torch::Tensor> flat_parts;
        for (size_t k = i; k < j; ++k) flat_parts.push_back(tensors[k].detach().to(torch::kCPU, torch::kFloat32).reshape({-1}));
        std::vector<torch::Tensor> bucket = {torch::cat(flat_parts)};
        group_->allreduce(bucket)->wait();
        bucket[0].div_(double(world_));
        int64_t at = 0;
        for (size_t k = i; k < j; ++k) {
            const int64_t n = tensors[k].numel();
            tensors[k].detach().copy_(bucket[0].slice(0, at, at + n).view_as(tensors[k]));
            at += n;
        }
        i = j;
    }
}

void DataParallel::barrier() {
    if (world_ > 1) group_->barrier()->wait();
}

}  // namespace lit::train
