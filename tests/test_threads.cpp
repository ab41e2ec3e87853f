// test_threads: the engine's thread count, fixed or chosen from the cores other processes leave free; the
// arithmetic against hand-computed samples, and `auto` against real spinning processes on every core.
#include "lit/config.h"
#include "lit/threads.h"

#include <gtest/gtest.h>

#include <csignal>
#include <cstdlib>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

namespace {

using lit::CpuSample;
using lit::EngineThreads;

TEST(Threads, OthersBusyCoresTakesThisProcessOut) {
    // two cores, 200 ticks of wall time (400 machine ticks): 300 busy, 100 of them ours -> 1 core of others
    const CpuSample before{1000, 2000, 100, 2}, after{1300, 2400, 200, 2};
    EXPECT_DOUBLE_EQ(lit::others_busy_cores(before, after), 1.0);
    // all busy time ours -> nobody else
    EXPECT_DOUBLE_EQ(lit::others_busy_cores(before, CpuSample{1300, 2400, 400, 2}), 0.0);
    // no time passed (or a counter went back): nothing to say, zero
    EXPECT_DOUBLE_EQ(lit::others_busy_cores(after, before), 0.0);
}

TEST(Threads, FreeCoreThreadsRoundsAndKeepsOne) {
    EXPECT_EQ(lit::free_core_threads(1.0, 2), 1);
    EXPECT_EQ(lit::free_core_threads(0.2, 2), 2);
    EXPECT_EQ(lit::free_core_threads(0.6, 2), 1);
    EXPECT_EQ(lit::free_core_threads(1.9, 2), 1);  // everything busy: still one thread
    EXPECT_EQ(lit::free_core_threads(0.0, 16), 16);
    EXPECT_EQ(lit::free_core_threads(5.4, 16), 11);
}

TEST(Threads, ParseTakesAutoOrACountAndNamesTheBadText) {
    EXPECT_EQ(lit::parse_threads("auto", "--threads"), EngineThreads::automatic);
    EXPECT_EQ(lit::parse_threads("3", "--threads"), 3);
    for (const char* bad : {"0", "-1", "two", "", "2x"}) {
        try {
            lit::parse_threads(bad, "batching.engine_threads");
            ADD_FAILURE() << bad;
        } catch (const lit::Error& e) {
            EXPECT_NE(std::string(e.what()).find("batching.engine_threads"), std::string::npos) << e.what();
            EXPECT_NE(std::string(e.what()).find("'" + std::string(bad) + "'"), std::string::npos) << e.what();
        }
    }
}

TEST(Threads, FixedCountIsSharedAmongWorkers) {
    unsetenv("OMP_NUM_THREADS");
    EngineThreads t(3);
    EXPECT_FALSE(t.is_auto());
    EXPECT_EQ(t.threads(), 3);
    EXPECT_EQ(t.apply(), 3);
    EXPECT_EQ(t.apply(2), 1);
    EXPECT_EQ(t.apply(5), 1);
    EXPECT_NE(t.describe().find("fixed"), std::string::npos);
    EXPECT_THROW(EngineThreads(-1), lit::Error);
}

TEST(Threads, OmpNumThreadsInTheEnvironmentWinsOverAutoNotOverACount) {
    setenv("OMP_NUM_THREADS", "2", 1);
    EngineThreads t(EngineThreads::automatic), counted(3);
    unsetenv("OMP_NUM_THREADS");
    EXPECT_FALSE(t.is_auto());
    EXPECT_EQ(t.threads(), 2);
    EXPECT_NE(t.describe().find("OMP_NUM_THREADS"), std::string::npos);
    EXPECT_EQ(counted.threads(), 3);
    EXPECT_NE(counted.describe().find("the command line"), std::string::npos);
}

// a process that spins on one core until killed
pid_t spinner() {
    const pid_t pid = fork();
    if (pid == 0) {
        for (volatile uint64_t i = 0;; ++i) {
        }
    }
    return pid;
}

TEST(Threads, AutoLeavesCoresThatOtherProcessesKeepBusy) {
    unsetenv("OMP_NUM_THREADS");
    // measured once on a machine as it is, then re-measured while every usable core spins in another process
    EngineThreads t(EngineThreads::automatic, std::chrono::milliseconds(0), std::chrono::milliseconds(50));
    EXPECT_TRUE(t.is_auto());
    EXPECT_GE(t.threads(), 1);
    EXPECT_LE(t.threads(), lit::usable_cores());
    std::vector<pid_t> spinners;
    for (int i = 0; i < lit::usable_cores(); ++i) spinners.push_back(spinner());
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    const int under_load = t.apply();  // recheck 0: measures the 600 ms just passed
    for (pid_t p : spinners) kill(p, SIGKILL);
    for (pid_t p : spinners) waitpid(p, nullptr, 0);
    EXPECT_EQ(under_load, 1) << t.describe();
    EXPECT_NE(t.describe().find("auto"), std::string::npos);
}

}  // namespace
