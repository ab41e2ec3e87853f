// tool_run.h: runs a command-line tool as a user does (through the shell), for the tests of the tools.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

struct ToolRun {
    int status = -1;  // exit status; -1 when it did not exit normally
    std::string out;  // stdout and stderr
};

inline ToolRun run_tool(const std::string& command) {
    ToolRun r;
    FILE* p = ::popen((command + " 2>&1").c_str(), "r");
    if (!p) return r;
    char buf[4096];
    for (size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) r.out.append(buf, n);
    const int st = ::pclose(p);
    r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
    return r;
}
