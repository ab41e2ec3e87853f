// dedup.h - a resent request is answered from its first copy's result, never computed twice.
//
// DDS requests are keyed by (writer, client_id, request_id), as replies are matched: the writer is the GUID of
// the DataWriter the request came from (the server's sample info), so two clients that share a client_id, or a
// client restarted with its old id, are never taken for one. On arrival, admit() says what the copy is:
//   fresh      not seen within the window: compute it. Its reply then goes through replied(): an OK reply is
//              remembered, any other reply (BUSY, DEADLINE_EXCEEDED, INVALID_ARGUMENT, ...) forgets the key, so
//              a resend after an error is computed afresh.
//   in_flight  the first copy is still queued or computing: drop this one. Replies go to the shared reply topic,
//              so the first copy's reply answers the resend as well (it came from the same writer).
//   answered   answered OK within the window: write the remembered reply again (the first may have been lost),
//              whatever the resend carries. A client that reuses an id for another observation gets the old chunk.
// An answered entry lives `window` after its reply; at most `capacity` keys are kept (the oldest answered are
// dropped first). A zero window turns deduplication off: every copy is fresh.
#pragma once

#include "lit/wire.h"

#include <chrono>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <utility>

namespace lit::server {

struct DedupOptions {
    std::chrono::milliseconds window{10000};
    size_t capacity = 4096;
};

class Dedup {
public:
    using Clock = std::chrono::steady_clock;
    enum class Seen { fresh, in_flight, answered };

    explicit Dedup(DedupOptions o) : o_(o) {}
    // answered: *stored is the remembered reply
    Seen admit(const msg::Guid& writer, const std::string& client_id, uint64_t request_id, msg::Reply* stored,
               Clock::time_point now = Clock::now());
    // r.requester() is the writer its request was admitted under
    void replied(const msg::Reply& r, Clock::time_point now = Clock::now());
    size_t size() const;

private:
    using Key = std::tuple<msg::Guid, std::string, uint64_t>;
    struct Entry {
        std::optional<msg::Reply> reply;  // empty while in flight
        Clock::time_point answered_at;
    };
    void expire(Clock::time_point now);  // with mutex_ held

    DedupOptions o_;
    mutable std::mutex mutex_;
    std::map<Key, Entry> entries_;
    std::deque<std::pair<Key, Clock::time_point>> answered_order_;  // (key, answered_at), oldest first
};

}  // namespace lit::server
