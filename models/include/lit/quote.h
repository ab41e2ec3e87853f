// lit/quote.h - a client's string inside a reply's message or a log line: a short prefix, valid UTF-8, control
// characters escaped, so that no message carries what a client sent whole or raw.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>

namespace lit {

// at most this many bytes of a client's string are quoted
constexpr size_t max_quote_bytes = 64;

// 'text' with JSON's escapes (\" \\ \n \u0001 ...) and each byte that is not UTF-8 read as U+FFFD (nlohmann's
// replace handler); a longer string gives its first max_quote_bytes, then "... (N bytes)".
inline std::string quote(std::string_view text) {
    const bool cut = text.size() > max_quote_bytes;
    const std::string json = nlohmann::json(std::string(text.substr(0, max_quote_bytes)))
                                 .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    std::string out = "'";
    out.append(json, 1, json.size() - 2);  // without JSON's double quotes
    out += '\'';
    if (cut) out += "... (" + std::to_string(text.size()) + " bytes)";
    return out;
}

}  // namespace lit
