// batch.cpp - a batch's rows and device moves.
#include "batch.h"

namespace lit::train {

Batch Batch::rows(int64_t begin, int64_t end) const {
    auto cut = [&](const torch::Tensor& t) { return t.defined() ? t.slice(0, begin, end) : t; };
    return {cut(tokens), cut(lang_mask), cut(state), cut(patches), cut(actions), cut(goal), cut(goal_valid)};
}

Batch Batch::to(const torch::Device& device) const {
    auto move = [&](const torch::Tensor& t) { return t.defined() ? t.to(device) : t; };
    return {move(tokens), move(lang_mask), move(state), move(patches), move(actions), move(goal), move(goal_valid)};
}

}  // namespace lit::train
