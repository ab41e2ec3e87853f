// tokenizer.h - the word-level tokenizer of docs/model.md.
#pragma once

#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace lit {

class Tokenizer {
public:
    // vocabulary[0] must be "<unk>"; words must be unique, lower-case, letters and digits only. Throws Error.
    explicit Tokenizer(std::vector<std::string> vocabulary);
    // lower-cases, splits at every non-alphanumeric character, maps unknown words to 0, keeps max_tokens;
    // `unknown`, when given, receives each distinct word (of the kept ones) that was mapped to 0.
    std::vector<int> encode(std::string_view text, int max_tokens, std::vector<std::string>* unknown = nullptr) const;
    // the words of a text (also used to build vocabularies from training instructions).
    static std::vector<std::string> words(std::string_view text);
    const std::vector<std::string>& vocabulary() const { return vocabulary_; }

private:
    std::vector<std::string> vocabulary_;
    std::unordered_map<std::string, int> ids_;
};

}  // namespace lit
