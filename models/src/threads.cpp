// threads.cpp - the engine's OpenMP team size: fixed, or the cores other processes leave free.
#include "lit/threads.h"

#include "lit/config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sched.h>
#include <sstream>
#include <thread>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace lit {

CpuSample CpuSample::now() {
    CpuSample s;
    std::ifstream stat("/proc/stat");
    std::string line;
    int cores = 0;
    while (std::getline(stat, line)) {
        if (line.rfind("cpu ", 0) == 0) {
            std::istringstream in(line.substr(4));
            uint64_t v[10] = {}, total = 0;
            for (int i = 0; i < 10 && (in >> v[i]); ++i) total += v[i];
            // user nice system idle iowait irq softirq steal guest guest_nice; guest time is already in user
            total -= v[8] + v[9];
            s.total = total;
            s.busy = total - v[3] - v[4];
        } else if (line.rfind("cpu", 0) == 0) {
            ++cores;
        }
    }
    s.cores = std::max(cores, 1);
    s.self = self_cpu_ticks();
    return s;
}

uint64_t self_cpu_ticks() {
    std::ifstream stat("/proc/self/stat");
    std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
    // fields after the command name (which may hold spaces) start at state, field 3; utime and stime are 14, 15
    const size_t close = text.rfind(')');
    if (close == std::string::npos) return 0;
    std::istringstream in(text.substr(close + 2));
    std::string field;
    uint64_t ticks = 0;
    for (int f = 3; f <= 15 && (in >> field); ++f)
        if (f == 14 || f == 15) ticks += std::strtoull(field.c_str(), nullptr, 10);
    return ticks;
}

double others_busy_cores(const CpuSample& before, const CpuSample& after) {
    if (after.total <= before.total) return 0;
    // total ticks advance by `cores` per tick of wall time
    const double wall = double(after.total - before.total) / after.cores;
    const double busy = double(after.busy - before.busy) - double(after.self - before.self);
    return std::max(0.0, busy / wall);
}

int free_core_threads(double others_busy, int usable_cores) {
    return std::clamp(int(std::lround(usable_cores - others_busy)), 1, std::max(usable_cores, 1));
}

int usable_cores() {
    cpu_set_t set;
    if (sched_getaffinity(0, sizeof set, &set) == 0) return std::max(CPU_COUNT(&set), 1);
    return int(std::max(1u, std::thread::hardware_concurrency()));
}

int parse_threads(const std::string& text, const std::string& what) {
    if (text == "auto") return EngineThreads::automatic;
    char* end = nullptr;
    const long n = std::strtol(text.c_str(), &end, 10);
    if (text.empty() || *end != '\0' || n < 1 || n > 1024)
        throw Error(what + " must be auto or a thread count of at least 1, not '" + text + "'");
    return int(n);
}

EngineThreads::EngineThreads(int requested, std::chrono::milliseconds recheck, std::chrono::milliseconds first_look)
    : recheck_(recheck) {
    if (requested < 0) throw Error("engine threads must be 0 (auto) or at least 1, not " + std::to_string(requested));
    // an explicit count beats the environment, as a flag beats a default
    if (requested != automatic) {
        threads_ = requested;
        fixed_by_ = "the command line or config";
        return;
    }
    if (const char* env = std::getenv("OMP_NUM_THREADS"); env && std::atoi(env) > 0) {
        threads_ = std::atoi(env);
        fixed_by_ = "OMP_NUM_THREADS";
        return;
    }
    auto_ = true;
    sample_ = CpuSample::now();
    std::this_thread::sleep_for(first_look);
    measure();
}

void EngineThreads::measure() {
    const CpuSample now = CpuSample::now();
    const int usable = usable_cores();
    // on a host with more cores than this process may use (a cpuset), others' work is taken as spread evenly
    others_ = others_busy_cores(sample_, now) * std::min(1.0, double(usable) / now.cores);
    threads_ = free_core_threads(others_, usable);
    sample_ = now;
    last_ = std::chrono::steady_clock::now();
}

int EngineThreads::apply(int sharers) {
    int n;
    {
        std::lock_guard lock(mutex_);
        if (auto_ && std::chrono::steady_clock::now() - last_ >= recheck_) measure();
        n = std::max(1, threads_ / std::max(sharers, 1));
    }
#ifdef _OPENMP
    omp_set_num_threads(n);
#endif
    return n;
}

int EngineThreads::threads() const {
    std::lock_guard lock(mutex_);
    return threads_;
}

std::string EngineThreads::describe() const {
    std::lock_guard lock(mutex_);
    char b[200];
    if (auto_)
        std::snprintf(b, sizeof b, "engine threads: auto, %d of %d cores (other processes kept %.1f busy); "
                      "re-measured every %lld ms", threads_, usable_cores(), others_, (long long)recheck_.count());
    else
        std::snprintf(b, sizeof b, "engine threads: %d, fixed by %s", threads_, fixed_by_.c_str());
    return b;
}

}  // namespace lit
