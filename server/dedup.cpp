#include "dedup.h"

namespace lit::server {

Dedup::Seen Dedup::admit(const msg::Guid& writer, const std::string& client_id, uint64_t request_id, msg::Reply* stored,
                         Clock::time_point now) {
    if (o_.window.count() <= 0) return Seen::fresh;
    std::lock_guard lock(mutex_);
    expire(now);
    auto [it, inserted] = entries_.try_emplace(Key{writer, client_id, request_id});
    if (inserted) return Seen::fresh;  // in flight from now on
    if (!it->second.reply) return Seen::in_flight;
    if (stored) *stored = *it->second.reply;
    return Seen::answered;
}

void Dedup::replied(const msg::Reply& r, Clock::time_point now) {
    if (o_.window.count() <= 0) return;
    std::lock_guard lock(mutex_);
    Key key{r.requester(), r.client_id(), r.request_id()};
    if (r.status() != msg::OK) {  // an error is not a result: a resend is computed afresh
        entries_.erase(key);
        return;
    }
    Entry& e = entries_[key];
    e.reply = r;
    e.answered_at = now;
    answered_order_.emplace_back(std::move(key), now);
    expire(now);
}

size_t Dedup::size() const {
    std::lock_guard lock(mutex_);
    return entries_.size();
}

void Dedup::expire(Clock::time_point now) {
    while (!answered_order_.empty() &&
           (answered_order_.front().second + o_.window <= now || entries_.size() > o_.capacity)) {
        const auto& [key, at] = answered_order_.front();
        auto it = entries_.find(key);
        // a key answered again later (a refreshed resend) has a newer place further back
        if (it != entries_.end() && it->second.reply && it->second.answered_at == at) entries_.erase(it);
        answered_order_.pop_front();
    }
}

}  // namespace lit::server
