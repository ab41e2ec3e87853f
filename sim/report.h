// report.h - what an evaluation's outcomes say, for a person: success per task, suite and perturbation dimension
// with 95% Wilson intervals, failures by stage, as JSON (PREFIX.json), Markdown (PREFIX.md) and a chart (PREFIX.png).
#pragma once

#include "eval.h"

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace lit::sim {

// the 95% Wilson score interval of k successes in n trials, as [low, high].
std::pair<double, double> wilson95(int k, int n);

// success per task, per suite and per perturbation dimension, each with its 95% Wilson interval;
// Overall = unweighted mean of the dimensions; per suite, the failures counted by stage (GoalProgress).
nlohmann::json summarize(const std::vector<Outcome>& outcomes);
std::string to_markdown(const nlohmann::json& summary);
// a bar chart of success per suite and per dimension (PNG).
void write_success_chart(const nlohmann::json& summary, const std::string& path);

}  // namespace lit::sim
