// threads.h - how many OpenMP threads the engine's kernels use.
//
// A team of OpenMP threads on cores that other processes also use waits at every barrier for a member the
// kernel has descheduled: lit-server answered at p50 2.7 s instead of 3 ms beside one other job on this 2-core
// machine (docs/performance.md, "Threads"). `auto` therefore uses only the cores other processes leave free,
// measured from /proc/stat, and measures again as it runs; an idle machine still gets every core.
//
//   lit::EngineThreads threads(lit::EngineThreads::automatic);   // or a fixed count, e.g. 1
//   std::printf("%s\n", threads.describe().c_str());
//   threads.apply();   // on the thread that calls the engine, before each call
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace lit {

// cumulative CPU time, in clock ticks: the whole machine's busy and total, and this process's own.
struct CpuSample {
    uint64_t busy = 0, total = 0;  // /proc/stat "cpu": total = every field, busy = total - idle - iowait
    uint64_t self = 0;             // /proc/self/stat utime + stime
    int cores = 1;                 // cpuN lines in /proc/stat
    static CpuSample now();        // zeros when /proc cannot be read (then `auto` means every usable core)
};

// this process's CPU time so far, in clock ticks (/proc/self/stat utime + stime); 0 when unreadable.
uint64_t self_cpu_ticks();

// cores busy with other processes' work between two samples (this process's own time taken out).
double others_busy_cores(const CpuSample& before, const CpuSample& after);
// the thread count `auto` picks: the usable cores minus those others keep busy, rounded, at least 1.
int free_core_threads(double others_busy, int usable_cores);
// cores this process may run on (its affinity mask).
int usable_cores();

// "auto" -> EngineThreads::automatic, "N" (N >= 1) -> N; anything else throws Error naming `what` and the text.
int parse_threads(const std::string& text, const std::string& what);

class EngineThreads {
public:
    static constexpr int automatic = 0;
    // requested: automatic or a fixed count >= 1, which wins; with automatic, OMP_NUM_THREADS in the environment
    // fixes the count instead.
    // automatic measures the machine for `first_look` now, then again whenever apply() finds `recheck` passed.
    explicit EngineThreads(int requested, std::chrono::milliseconds recheck = std::chrono::seconds(1),
                           std::chrono::milliseconds first_look = std::chrono::milliseconds(100));
    // sets the calling thread's OpenMP team size for the engine calls that follow and returns it: the count,
    // divided among `sharers` threads that call the engine at the same time (a server's batch workers).
    // Thread-safe.
    int apply(int sharers = 1);
    int threads() const;
    bool is_auto() const { return auto_; }
    // what was chosen and why, for the start-up log: "engine threads: auto, 1 of 2 cores (others busy 1.2)"
    std::string describe() const;

private:
    mutable std::mutex mutex_;
    bool auto_ = false;
    int threads_ = 1;
    double others_ = 0;
    std::string fixed_by_;
    std::chrono::milliseconds recheck_;
    std::chrono::steady_clock::time_point last_;
    CpuSample sample_;
    void measure();
};

}  // namespace lit
