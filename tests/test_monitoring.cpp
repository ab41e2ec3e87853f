// test_monitoring: what the monitoring files in docker/ ask of the server exists. Every metric the Grafana
// dashboard queries is one Metrics exports (names read from a real scrape), Prometheus scrapes the port
// configs/server.yaml serves on, and every file the compose file mounts is in the repository.
#include "metrics.h"
#include "service.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

namespace {

namespace fs = std::filesystem;

std::set<std::string> exported_names() {
    lit::server::Metrics m;
    m.reply("tiny", "abc", lit::msg::OK, 0.003);
    m.computed("tiny", 0.001, 0.001, 0.002);
    m.batch("tiny", 1);
    m.loaded("tiny", "abc", true);
    m.load_failed("tiny");
    std::set<std::string> names;
    std::istringstream in(m.scrape(0, 0, 1));
    for (std::string line; std::getline(in, line);) {
        std::smatch t;
        static const std::regex type(R"(^# TYPE (\S+) (\S+))");
        if (!std::regex_search(line, t, type)) continue;
        names.insert(t[1]);
        if (t[2] == "histogram")
            for (const char* s : {"_bucket", "_sum", "_count"}) names.insert(t[1].str() + s);
    }
    return names;
}

TEST(Monitoring, TheDashboardQueriesOnlyExportedMetrics) {
    const auto names = exported_names();
    EXPECT_TRUE(names.count("lit_requests_total"));
    EXPECT_TRUE(names.count("lit_request_duration_seconds_bucket"));
    std::ifstream in("docker/grafana/lit-serve.json");
    ASSERT_TRUE(in) << "docker/grafana/lit-serve.json";
    const auto dash = nlohmann::json::parse(in);
    int queried = 0;
    static const std::regex metric(R"(\b(lit_[a-z_]+|process_[a-z_]+))");
    for (const auto& panel : dash["panels"])
        for (const auto& target : panel["targets"]) {
            const std::string expr = target["expr"];
            for (std::sregex_iterator it(expr.begin(), expr.end(), metric), end; it != end; ++it, ++queried)
                EXPECT_TRUE(names.count((*it)[1])) << (*it)[1] << " in panel '" << panel["title"] << "'";
        }
    EXPECT_GE(queried, 10);
}

TEST(Monitoring, PrometheusScrapesThePortTheServerServesOn) {
    const auto server = lit::server::load_server_options("configs/server.yaml");
    const YAML::Node prom = YAML::LoadFile("docker/prometheus.yml");
    const auto targets = prom["scrape_configs"][0]["static_configs"][0]["targets"];
    ASSERT_GE(targets.size(), 2u);  // both replicas
    for (const auto& t : targets) {
        const std::string target = t.as<std::string>();
        EXPECT_EQ(target.substr(target.rfind(':') + 1), std::to_string(server.http_port)) << target;
    }
    // the compose file's replicas listen beyond their container's loopback, and every mounted file exists
    const YAML::Node compose = YAML::LoadFile("docker/compose.yaml");
    for (const char* replica : {"server-a", "server-b"}) {
        const auto cmd = compose["services"][replica]["command"].as<std::vector<std::string>>();
        const auto at = std::find(cmd.begin(), cmd.end(), "--http-address");
        ASSERT_NE(at, cmd.end()) << replica;
        EXPECT_EQ(*(at + 1), "0.0.0.0") << replica;
    }
    for (const auto& service : compose["services"])
        for (const auto& volume : service.second["volumes"]) {
            const std::string v = volume.as<std::string>();
            const std::string host = v.substr(0, v.find(':'));
            if (host.rfind("./", 0) == 0) {
                EXPECT_TRUE(fs::exists(fs::path("docker") / host)) << v;
            }
        }
}

// the Kubernetes manifests, offline (no cluster here): each document parses, runs only the image the docker
// files build, and probes the paths and port the server serves
TEST(Monitoring, KubernetesManifestsNameOnlyOurImagesAndProbes) {
    const auto server = lit::server::load_server_options("configs/server.yaml");
    int containers = 0, probes = 0;
    for (const auto& file : fs::directory_iterator("docker/k8s")) {
        if (file.path().extension() != ".yaml") continue;
        for (const YAML::Node& doc : YAML::LoadAllFromFile(file.path().string())) {
            ASSERT_TRUE(doc["kind"]) << file.path();
            if (doc["kind"].as<std::string>() != "Deployment") continue;
            for (const auto& c : doc["spec"]["template"]["spec"]["containers"]) {
                ++containers;
                EXPECT_EQ(c["image"].as<std::string>(), "lit-server") << file.path();  // docker/Dockerfile.server
                for (const char* probe : {"livenessProbe", "readinessProbe"}) {
                    if (!c[probe]) continue;
                    ++probes;
                    EXPECT_EQ(c[probe]["httpGet"]["port"].as<int>(), server.http_port) << file.path();
                    EXPECT_EQ(c[probe]["httpGet"]["path"].as<std::string>(),
                              std::string(probe) == "livenessProbe" ? "/healthz" : "/readyz");
                }
            }
        }
    }
    EXPECT_EQ(containers, 2);  // the discovery server and lit-server
    EXPECT_EQ(probes, 2);
}

}  // namespace
