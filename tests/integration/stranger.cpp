// stranger: a participant for test_security, in a process of its own (Cyclone shares one security
// configuration per domain and process, so a stranger cannot live beside the trusted client).
//   stranger <vendor> <domain> <enclave|-> <ms> [send]
// Reads every lit topic its permissions allow for ms milliseconds and prints "heard <samples>";
// with "send", also writes a policy request and an UNLOAD of "tiny" every 100 ms.
#include "lit/wire.h"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

int main(int argc, char** argv) {
    if (argc < 5) {
        std::fprintf(stderr, "usage: stranger <vendor> <domain> <enclave|-> <ms> [send]\n");
        return 2;
    }
    lit::wire::Options o{.vendor = lit::wire::parse_vendor(argv[1]),
                         .domain = std::stoi(argv[2]),
                         .fastdds_profiles = "configs/qos/fastdds_loopback.xml",
                         .cyclone_config = "configs/qos/cyclone_loopback.xml",
                         .security_enclave = std::strcmp(argv[3], "-") == 0 ? "" : argv[3]};
    const auto ms = std::chrono::milliseconds(std::stoi(argv[4]));
    const bool send = argc > 5 && std::strcmp(argv[5], "send") == 0;

    auto dds = lit::wire::Participant::create(o);
    std::atomic<int> samples{0};
    std::vector<std::unique_ptr<lit::wire::RawReader>> readers;
    const auto listen = [&]<class T>(T*) {
        try {
            readers.push_back(dds->reader<T>([&](const T& s) {
                // its own requests come back to it; a reply to it would be a leak, so it counts
                if constexpr (std::is_same_v<T, lit::msg::Request> || std::is_same_v<T, lit::msg::ControlRequest>)
                    if (s.client_id() == "stranger") return;
                ++samples;
            }));
        } catch (const std::runtime_error&) {  // refused by its own permissions: not a way in either
        }
    };
    listen((lit::msg::Request*)nullptr);
    listen((lit::msg::Reply*)nullptr);
    listen((lit::msg::ControlRequest*)nullptr);
    listen((lit::msg::ControlReply*)nullptr);
    listen((lit::msg::Metadata*)nullptr);
    listen((lit::msg::ServerStatus*)nullptr);
    std::unique_ptr<lit::wire::Writer<lit::msg::Request>> requests;
    std::unique_ptr<lit::wire::Writer<lit::msg::ControlRequest>> control;
    if (send) {
        requests = dds->writer<lit::msg::Request>();
        control = dds->writer<lit::msg::ControlRequest>();
    }
    lit::msg::Request rq;
    rq.client_id("stranger");
    rq.instruction("pick up the red cube");
    lit::msg::ControlRequest c;
    c.client_id("stranger");
    c.op(lit::msg::UNLOAD);
    c.model("tiny");
    const auto until = std::chrono::steady_clock::now() + ms;
    for (uint64_t i = 1; std::chrono::steady_clock::now() < until; ++i) {
        if (send) {
            rq.request_id(i);
            c.request_id(i);
            requests->write(rq);
            control->write(c);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    readers.clear();
    std::printf("heard %d\n", samples.load());
    return 0;
}
