// common.h - what the lit tools share: DDS flags (observations from files: lit/observation_files.h).
#pragma once

#include "lit/client.h"
#include "lit/observation_files.h"

#include "lit/cli.h"

namespace lit::tools {

// --vendor, --domain, each vendor's config file and the security enclave; defaults stay on loopback (one host).
struct DdsFlags {
    std::string vendor = wire::to_string(wire::default_vendor());
    wire::Options options{.fastdds_profiles = "configs/qos/fastdds_loopback.xml",
                          .cyclone_config = "configs/qos/cyclone_loopback.xml"};
    void add(CLI::App& app) {
        app.add_option("--vendor", vendor, "fastdds or cyclone")->capture_default_str();
        app.add_option("--domain", options.domain, "DDS domain id")->capture_default_str();
        app.add_option("--fastdds-profiles", options.fastdds_profiles)->capture_default_str();
        app.add_option("--cyclone-config", options.cyclone_config)->capture_default_str();
        app.add_option("--security-enclave", options.security_enclave,
                       "DDS Security: keystore/enclaves/<identity> of scripts/make_keystore.sh (empty: off)");
    }
    wire::Options get() const {
        wire::Options o = options;
        o.vendor = wire::parse_vendor(vendor);
        return o;
    }
};

}  // namespace lit::tools
