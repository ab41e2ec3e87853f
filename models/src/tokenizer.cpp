// tokenizer.cpp - lower-case word splitting and vocabulary lookup.
#include "lit/tokenizer.h"

#include <algorithm>

#include "lit/config.h"

#include <cctype>

namespace lit {

namespace {
// ascii letters and digits form words; bytes >= 0x80 too, so UTF-8 words stay whole (and map to <unk>).
bool word_char(unsigned char c) { return std::isalnum(c) || c >= 0x80; }
}  // namespace

std::vector<std::string> Tokenizer::words(std::string_view text) {
    std::vector<std::string> out;
    std::string word;
    for (unsigned char c : text) {
        if (word_char(c)) {
            word.push_back(char(std::tolower(c)));
        } else if (!word.empty()) {
            out.push_back(std::move(word));
            word.clear();
        }
    }
    if (!word.empty()) out.push_back(std::move(word));
    return out;
}

Tokenizer::Tokenizer(std::vector<std::string> vocabulary) : vocabulary_(std::move(vocabulary)) {
    if (vocabulary_.empty() || vocabulary_[0] != "<unk>") throw Error("vocabulary: entry 0 must be \"<unk>\"");
    for (size_t i = 1; i < vocabulary_.size(); ++i) {
        const auto& w = vocabulary_[i];
        if (words(w) != std::vector<std::string>{w})
            throw Error("vocabulary: entry " + std::to_string(i) + " ('" + w + "') is not one lower-case word");
        if (!ids_.emplace(w, int(i)).second) throw Error("vocabulary: '" + w + "' appears twice");
    }
}

std::vector<int> Tokenizer::encode(std::string_view text, int max_tokens, std::vector<std::string>* unknown) const {
    std::vector<int> ids;
    for (const auto& w : words(text)) {
        if (int(ids.size()) == max_tokens) break;
        auto it = ids_.find(w);
        ids.push_back(it == ids_.end() ? 0 : it->second);
        if (it == ids_.end() && unknown && std::find(unknown->begin(), unknown->end(), w) == unknown->end())
            unknown->push_back(w);
    }
    return ids;
}

}  // namespace lit
