// distributed.h - data-parallel training over torch.distributed's c10d: a TCPStore rendezvous and a
// ProcessGroupGloo, the engine PyTorch's DistributedDataParallel uses on CPUs (docs/training.md, "Several
// processes"). Every rank holds the whole model; after backward the gradients are averaged across ranks.
//
//   DataParallel dp(2, rank, "127.0.0.1:29500");   // blocks until every rank has joined
//   loss.backward();
//   dp.average(grads, extras);                       // grads and a few scalars, averaged over the ranks
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

namespace c10d {
class ProcessGroupGloo;
class TCPStore;
}  // namespace c10d

namespace lit::train {

class DataParallel {
public:
    // rank 0 serves the TCPStore at master ("host:port"); the others connect to it. Throws Error when the
    // rendezvous fails (wrong address, a rank missing past the timeout).
    DataParallel(int world_size, int rank, const std::string& master);
    ~DataParallel();

    int rank() const { return rank_; }
    int world_size() const { return world_; }

    // tensors <- mean over the ranks, in place, in buckets of at most bucket_bytes (flattened on the CPU:
    // Debian's LibTorch has no NCCL, so CUDA gradients travel through host memory too).
    void average(const std::vector<torch::Tensor>& tensors, size_t bucket_bytes = 16u << 20);
    // waits for every rank
    void barrier();

private:
    int world_, rank_;
    c10::intrusive_ptr<c10d::TCPStore> store_;
    c10::intrusive_ptr<c10d::ProcessGroupGloo> group_;
};

// "host:port" -> (host, port); throws Error for anything else.
std::pair<std::string, uint16_t> parse_master(const std::string& master);

}  // namespace lit::train
