// test_server_config: configs/server.yaml -> ServerOptions, every key read into its field, every unknown key
// and bad value refused with the file and the key named.
#include "service.h"

#include "lit/quote.h"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <fstream>
#include <sstream>

namespace {

namespace fs = std::filesystem;
using lit::server::load_server_options;

class ServerConfig : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("lit_server_config_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    std::string write(const std::string& text) {
        const std::string p = (dir_ / ("s" + std::to_string(n_++) + ".yaml")).string();
        std::ofstream(p) << text;
        return p;
    }
    // the error load_server_options throws for this YAML text ("" when it loads).
    std::string error_of(const std::string& text) {
        try {
            load_server_options(write(text));
        } catch (const lit::Error& e) {
            return e.what();
        }
        return "";
    }
    fs::path dir_;
    int n_ = 0;
};

TEST_F(ServerConfig, EveryKeyReachesItsField) {
    // every key at a value other than its built-in default
    const auto o = load_server_options(write(R"(
server_id: replica-7
dds:
  vendor: cyclone
  domain: 42
  fastdds_profiles: a/fastdds.xml
  cyclone_config: b/cyclone.xml
  security_enclave: keystore/enclaves/lit-server
models:
  repository: some/repo
  default: small
  watch: true
  watch_interval_ms: 250
  storage: map
  checkpoints: {small: x/small.safetensors, big: y/big.safetensors}
  precision: bf16
  precisions: {big: fp32}
batching:
  max_batch_size: 5
  max_queue_delay_us: 1234
  max_queue_size: 77
  instances: 3
  engine_threads: 2
preparing: {threads: 4, max_per_client: 9}
limits:
  max_name_bytes: 40
  max_instruction_bytes: 64
  max_image_bytes: 1000
  max_image_side: 20
  max_images: 3
duplicates: {window_ms: 2500, capacity: 99}
http:
  address: 0.0.0.0
  port: 9999
websocket:
  address: 0.0.0.0
  port: 8000
  api_key: k3y
  max_frame_bytes: 1000000
  max_in_flight: 2
  idle_timeout_s: 30
  io_threads: 2
  keys: {images: {cam_high: agentview, cam_wrist: wrist}, state: joints, instruction: task}
  model_keys:
    aloha: {state: qpos}
status_period_ms: 4321
)"));
    EXPECT_EQ(o.server_id, "replica-7");
    EXPECT_EQ(o.dds.vendor, lit::wire::Vendor::cyclone);
    EXPECT_EQ(o.dds.domain, 42);
    EXPECT_EQ(o.dds.fastdds_profiles, "a/fastdds.xml");
    EXPECT_EQ(o.dds.cyclone_config, "b/cyclone.xml");
    EXPECT_EQ(o.dds.security_enclave, "keystore/enclaves/lit-server");
    EXPECT_EQ(o.repository, "some/repo");
    EXPECT_EQ(o.default_model, "small");
    EXPECT_TRUE(o.watch);
    EXPECT_EQ(o.watch_interval, std::chrono::milliseconds(250));
    EXPECT_EQ(o.checkpoint_storage, lit::CheckpointStorage::mapped);
    const std::vector<std::pair<std::string, std::string>> models = {{"small", "x/small.safetensors"}, {"big", "y/big.safetensors"}};
    EXPECT_EQ(o.models, models);  // in the file's order
    EXPECT_EQ(o.precisions.all, lit::Precision::bf16);
    EXPECT_EQ(o.precisions.of("small"), lit::Precision::bf16);
    EXPECT_EQ(o.precisions.of("big"), lit::Precision::fp32);
    EXPECT_EQ(o.batching.max_batch_size, 5);
    EXPECT_EQ(o.batching.max_queue_delay, std::chrono::microseconds(1234));
    EXPECT_EQ(o.batching.max_queue_size, 77u);
    EXPECT_EQ(o.batching.instances, 3);
    EXPECT_EQ(o.engine_threads, 2);
    EXPECT_EQ(o.preparing.threads, 4);
    EXPECT_EQ(o.preparing.max_per_client, 9u);
    EXPECT_EQ(o.limits.max_name_bytes, 40u);
    EXPECT_EQ(o.limits.max_instruction_bytes, 64u);
    EXPECT_EQ(o.limits.max_image_bytes, 1000u);
    EXPECT_EQ(o.limits.max_image_side, 20u);
    EXPECT_EQ(o.limits.max_images, 3u);
    EXPECT_EQ(o.duplicates.window, std::chrono::milliseconds(2500));
    EXPECT_EQ(o.duplicates.capacity, 99u);
    EXPECT_EQ(o.status_period, std::chrono::milliseconds(4321));
    EXPECT_EQ(o.http_address, "0.0.0.0");
    EXPECT_EQ(o.http_port, 9999);
    const auto& ws = o.websocket;
    EXPECT_EQ(ws.address, "0.0.0.0");
    EXPECT_EQ(ws.port, 8000);
    EXPECT_EQ(ws.api_key, "k3y");
    EXPECT_EQ(ws.max_frame_bytes, 1000000u);
    EXPECT_EQ(ws.max_in_flight, 2);
    EXPECT_EQ(ws.idle_timeout, std::chrono::seconds(30));
    EXPECT_EQ(ws.io_threads, 2);
    const std::vector<std::pair<std::string, std::string>> images = {{"cam_high", "agentview"}, {"cam_wrist", "wrist"}};
    EXPECT_EQ(ws.keys.images, images);
    EXPECT_EQ(ws.keys.state, "joints");
    EXPECT_EQ(ws.keys.instruction, "task");
    ASSERT_EQ(ws.model_keys.count("aloha"), 1u);  // a model's keys start from the shared ones
    EXPECT_EQ(ws.model_keys.at("aloha").state, "qpos");
    EXPECT_EQ(ws.model_keys.at("aloha").images, images);
    EXPECT_EQ(ws.model_keys.at("aloha").instruction, "task");
}

TEST_F(ServerConfig, WebsocketIsOffByDefaultWithOpenpisLiberoKeys) {
    const auto o = load_server_options(write("server_id: a\n"));
    EXPECT_EQ(o.websocket.port, 0);
    EXPECT_TRUE(o.websocket.api_key.empty());
    EXPECT_EQ(o.websocket.keys.state, "observation/state");
    EXPECT_EQ(o.websocket.keys.instruction, "prompt");
    ASSERT_EQ(o.websocket.keys.images.size(), 2u);
    EXPECT_EQ(o.websocket.keys.images[0], std::make_pair(std::string("observation/image"), std::string("agentview")));
    EXPECT_NE(error_of("websocket: {port: 70000}\n").find("websocket.port must be 0 (off) to 65535"), std::string::npos);
    EXPECT_NE(error_of("websocket: {max_in_flight: 0}\n").find("max_in_flight must be at least 1"), std::string::npos);
    EXPECT_NE(error_of("websocket: {keys: {image: x}}\n").find("websocket.keys: unknown key 'image'"), std::string::npos);
}

// a request that passes every check of check_request for a two-camera model with 8-D state
lit::msg::Request good_request() {
    lit::msg::Request r;
    r.instruction("pick up the red cube");
    r.state(std::vector<float>(8, 0.0f));
    for (const char* cam : {"agentview", "wrist"}) {
        lit::msg::Image img;
        img.camera(cam), img.encoding(lit::msg::RAW_RGB8), img.width(16), img.height(16);
        img.data(std::vector<uint8_t>(16 * 16 * 3, 7));
        r.images().push_back(img);
    }
    return r;
}

TEST(RequestLimits, EachBoundIsCheckedBeforeAnyWorkAndNamed) {
    lit::msg::ModelInfo info;
    info.state_dim(8), info.cameras({"agentview", "wrist"});
    lit::wire::RequestLimits lim;
    lim.max_instruction_bytes = 32, lim.max_image_bytes = 16 * 16 * 3, lim.max_image_side = 16, lim.max_images = 2;
    lim.max_name_bytes = 24;
    EXPECT_EQ(lit::wire::check_request(info, good_request(), lim), "");  // exactly at every bound passes
    auto r = good_request();
    r.instruction(std::string(33, 'a'));
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("33 bytes, over the limit of 32 (limits.max_instruction_bytes)"),
              std::string::npos);
    r = good_request();
    r.images().push_back(r.images()[0]);
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("3 images, over the limit of 2"), std::string::npos);
    // every name a client sends is bounded, before anything else is looked at
    for (auto set : std::vector<std::function<void(lit::msg::Request&, std::string)>>{
             [](lit::msg::Request& q, std::string s) { q.client_id(std::move(s)); },
             [](lit::msg::Request& q, std::string s) { q.server_id(std::move(s)); },
             [](lit::msg::Request& q, std::string s) { q.model(std::move(s)); }}) {
        r = good_request();
        set(r, std::string(24, 'n'));
        EXPECT_EQ(lit::wire::check_request(info, r, lim), "");
        set(r, std::string(25, 'n'));
        EXPECT_NE(lit::wire::check_request(info, r, lim).find("of 25 bytes, over the limit of 24 (limits.max_name_bytes)"),
                  std::string::npos) << lit::wire::check_request(info, r, lim);
        EXPECT_EQ(lit::wire::check_strings(r, lim), lit::wire::check_request(info, r, lim));
    }
    r = good_request();
    r.images()[0].camera(std::string(25, 'c'));
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("camera name of 25 bytes"), std::string::npos);
    r = good_request();
    r.images()[1].encoding(lit::msg::PNG), r.images()[1].data(std::vector<uint8_t>(16 * 16 * 3 + 1, 0));
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("camera 'wrist': 769 bytes of image data, over the limit of 768"),
              std::string::npos);
    r = good_request();
    r.images()[0].width(17), r.images()[0].height(1), r.images()[0].data(std::vector<uint8_t>(17 * 3, 0));
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("raw image of 17x1, over the limit of 16 pixels a side"),
              std::string::npos);
    // an encoded image's header size counts as a raw image's: a small PNG may decode to gigabytes
    r = good_request();
    r.images()[1].encoding(lit::msg::PNG), r.images()[1].width(0), r.images()[1].height(0);
    r.images()[1].data({0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R', 0, 0, 0, 17, 0, 0, 0, 1});
    EXPECT_NE(lit::wire::check_request(info, r, lim).find("camera 'wrist': PNG of 17x1 pixels, over the limit of 16 pixels a side"),
              std::string::npos);
    r.images()[1].data()[19] = 16;  // 16x1: within the bound, left to the engine's decoder
    EXPECT_EQ(lit::wire::check_request(info, r, lim), "");
    // the built-in defaults admit the 256x256 raw images clients send and refuse a 10 MB instruction
    r = good_request();
    EXPECT_EQ(lit::wire::check_request(info, r), "");
    r.instruction(std::string(10 << 20, 'a'));
    EXPECT_NE(lit::wire::check_request(info, r).find("limits.max_instruction_bytes"), std::string::npos);
}

// a client's string in a message: quoted, escaped, valid UTF-8 (nlohmann's own check agrees), a short prefix
TEST(Quoted, EscapesReplacesInvalidUtf8AndCutsLongStrings) {
    EXPECT_EQ(lit::quote("top"), "'top'");
    EXPECT_EQ(lit::quote("a\nb\"c\x01"), "'a\\nb\\\"c\\u0001'");
    EXPECT_EQ(lit::quote("caf\xc3\xa9"), "'caf\xc3\xa9'");        // valid UTF-8 kept
    EXPECT_EQ(lit::quote("ab\xff\xfe"), "'ab\xef\xbf\xbd\xef\xbf\xbd'");  // each bad byte U+FFFD
    const std::string cut = lit::quote(std::string(1000, 'x'));
    EXPECT_EQ(cut, "'" + std::string(lit::max_quote_bytes, 'x') + "'... (1000 bytes)");
    for (const std::string& s : {std::string("\xc3"), std::string(63, 'y') + "\xc3\xa9", std::string("\xed\xa0\x80")})
        EXPECT_NO_THROW((void)nlohmann::json(lit::quote(s)).dump()) << lit::quote(s);  // strict: throws on bad UTF-8
}

// auto (the shipped config's): bf16 where this build and CPU run it, else fp32, resolved when the config is read
TEST_F(ServerConfig, AutoPrecisionIsBf16WhereTheCpuRunsIt) {
    const auto o = load_server_options(write("models: {precision: auto, precisions: {big: fp32, other: auto}}\n"));
    const auto want = lit::precision_unavailable(lit::Precision::bf16).empty() ? lit::Precision::bf16 : lit::Precision::fp32;
    EXPECT_EQ(o.precisions.all, want);
    EXPECT_EQ(o.precisions.of("other"), want);
    EXPECT_EQ(o.precisions.of("big"), lit::Precision::fp32);
    EXPECT_EQ(load_server_options("configs/server.yaml").precisions.all, want);  // the shipped one
}

TEST_F(ServerConfig, AbsentKeysKeepTheBuiltInDefaults) {
    const auto o = load_server_options(write("server_id: x\n"));
    const lit::server::ServerOptions d;
    EXPECT_EQ(o.dds.vendor, d.dds.vendor);
    EXPECT_EQ(o.dds.domain, d.dds.domain);
    EXPECT_EQ(o.repository, d.repository);
    EXPECT_EQ(o.watch, d.watch);
    EXPECT_EQ(o.checkpoint_storage, d.checkpoint_storage);
    EXPECT_EQ(o.precisions.all, lit::Precision::fp32);
    EXPECT_TRUE(o.precisions.by_name.empty());
    EXPECT_EQ(o.batching.max_batch_size, d.batching.max_batch_size);
    EXPECT_EQ(o.batching.max_queue_delay, d.batching.max_queue_delay);
    EXPECT_EQ(o.batching.max_queue_size, d.batching.max_queue_size);
    EXPECT_EQ(o.batching.instances, d.batching.instances);
    EXPECT_EQ(o.preparing.threads, d.preparing.threads);
    EXPECT_EQ(o.preparing.max_per_client, d.preparing.max_per_client);
    EXPECT_EQ(o.status_period, d.status_period);
}

// --set KEY=VALUE gives every key a flag: it edits the YAML before it is read, so the same checks apply
TEST_F(ServerConfig, SetOverridesAnyKeyByItsDottedPath) {
    const std::string file = write("dds: {domain: 3}\nmodels: {repository: r, default: a}\n");
    const auto o = load_server_options(file, {"models.default=b", "dds.domain=9", "duplicates.window_ms=0",
                                              "models.checkpoints={x: x.safetensors}", "status_period_ms=250"});
    EXPECT_EQ(o.default_model, "b");
    EXPECT_EQ(o.repository, "r");  // untouched keys stay the file's
    EXPECT_EQ(o.dds.domain, 9);
    EXPECT_EQ(o.duplicates.window, std::chrono::milliseconds(0));  // a section the file lacks is made
    ASSERT_EQ(o.models.size(), 1u);
    EXPECT_EQ(o.models[0], std::make_pair(std::string("x"), std::string("x.safetensors")));
    EXPECT_EQ(o.status_period, std::chrono::milliseconds(250));
    // no file: the built-in defaults and the overrides
    const auto bare = load_server_options("", {"batching.max_batch_size=3"});
    EXPECT_EQ(bare.batching.max_batch_size, 3);
    EXPECT_EQ(bare.dds.domain, lit::server::ServerOptions{}.dds.domain);
    auto error = [&](std::vector<std::string> sets) {
        try {
            load_server_options(file, sets);
        } catch (const lit::Error& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    // a typo in an override is blamed on --set, not on the file, with the keys that section knows
    const std::string typo = error({"models.defualt=b"});
    EXPECT_EQ(typo.rfind("--set: models: unknown key 'defualt' (known: checkpoints, default, ", 0), 0u) << typo;
    EXPECT_EQ(typo.find(file), std::string::npos) << typo;
    EXPECT_EQ(error({"dds.domain=seven"}).rfind("--set: ", 0), 0u);  // a value that does not convert
    EXPECT_NE(error({"models.default"}).find("expected KEY=VALUE"), std::string::npos);
    EXPECT_NE(error({"dds.domain.x=1"}).find("'dds.domain' is not a section"), std::string::npos);
    EXPECT_NE(error({"batching.max_batch_size=0"}).find("max_batch_size must be at least 1"), std::string::npos);
}

TEST_F(ServerConfig, UnknownKeysAndBadValuesAreNamed) {
    EXPECT_NE(error_of("sever_id: x\n").find("unknown key 'sever_id'"), std::string::npos);
    EXPECT_NE(error_of("dds: {domian: 3}\n").find("dds: unknown key 'domian'"), std::string::npos);
    EXPECT_NE(error_of("models: {repo: x}\n").find("models: unknown key 'repo'"), std::string::npos);
    EXPECT_NE(error_of("batching: {max_batch: 4}\n").find("batching: unknown key 'max_batch'"), std::string::npos);
    EXPECT_NE(error_of("models: {storage: mmap}\n").find("models.storage must be copy or map"), std::string::npos);
    EXPECT_NE(error_of("models: {precision: fp16}\n").find("models.precision must be fp32, bf16 or auto, not 'fp16'"),
              std::string::npos);
    EXPECT_NE(error_of("models: {precisions: {small: int8}}\n").find("models.precisions.small must be fp32, bf16 or auto"),
              std::string::npos);
    EXPECT_NE(error_of("dds: {vendor: opendds}\n").find("opendds"), std::string::npos);
    EXPECT_NE(error_of("batching: {max_batch_size: 0}\n").find("max_batch_size must be at least 1"), std::string::npos);
    EXPECT_NE(error_of("batching: {max_queue_size: 0}\n").find("max_queue_size must be at least 1"), std::string::npos);
    EXPECT_NE(error_of("preparing: {threads: 0}\n").find("preparing.threads must be at least 1"), std::string::npos);
    EXPECT_NE(error_of("preparing: {max_per_client: 0}\n").find("preparing.max_per_client must be at least 1"),
              std::string::npos);
    EXPECT_NE(error_of("preparing: {workers: 2}\n").find("preparing: unknown key 'workers'"), std::string::npos);
    EXPECT_NE(error_of("http: {port: 70000}\n").find("http.port must be 0 (off) to 65535"), std::string::npos);
    EXPECT_NE(error_of("http: {adress: x}\n").find("http: unknown key 'adress'"), std::string::npos);
    EXPECT_NE(error_of("batching: {engine_threads: many}\n").find("batching.engine_threads must be auto or"),
              std::string::npos);
    const std::string typed = error_of("dds: {domain: seven}\n");  // yaml-cpp's conversion error, with the file
    EXPECT_NE(typed.find(".yaml"), std::string::npos) << typed;
    EXPECT_NE(typed.find("bad conversion"), std::string::npos) << typed;
    const std::string missing = error_of("");  // an empty file is a valid, empty config
    EXPECT_EQ(missing, "");
    try {
        load_server_options((dir_ / "absent.yaml").string());
        ADD_FAILURE() << "a missing file was accepted";
    } catch (const lit::Error& e) {
        EXPECT_NE(std::string(e.what()).find("cannot read the config file " + (dir_ / "absent.yaml").string() +
                                              ": No such file or directory"),
                  std::string::npos)
            << e.what();
    }
}

// the shipped QoS files are named relative to the repository root; tools started elsewhere still find them
TEST_F(ServerConfig, ShippedPathsAreFoundFromAnyWorkingDirectory) {
    const fs::path root = fs::current_path();
    const std::string profiles = "configs/qos/fastdds_loopback.xml";
    ASSERT_TRUE(fs::exists(profiles));
    EXPECT_EQ(lit::wire::resolve_shipped_path(profiles), profiles);  // found here: as given
    fs::create_directories(dir_ / "share/configs");
    std::ofstream(dir_ / "share/configs/only_in_share.xml") << "<x/>";
    fs::current_path(dir_);
    const std::string found = lit::wire::resolve_shipped_path(profiles);
    EXPECT_TRUE(fs::equivalent(found, root / profiles)) << found;  // from the source tree
    EXPECT_EQ(lit::wire::resolve_shipped_path("configs/absent.xml"), "configs/absent.xml");
    EXPECT_EQ(lit::wire::resolve_shipped_path("<Domain/>"), "<Domain/>");  // inline Cyclone XML is no path
    setenv("LIT_SHARE_DIR", (dir_ / "share").c_str(), 1);
    EXPECT_EQ(lit::wire::resolve_shipped_path("configs/only_in_share.xml"), (dir_ / "share/configs/only_in_share.xml").string());
    unsetenv("LIT_SHARE_DIR");
    // and a participant made from elsewhere with the shipped profiles loads them
    lit::wire::Options o;
    o.domain = 231, o.fastdds_profiles = profiles;
    EXPECT_NO_THROW(lit::wire::Participant::create(o));
    fs::current_path(root);
}

// Fast DDS's own messages (here its XML parser's) come out through spdlog, in our format, with no colour codes
TEST_F(ServerConfig, FastDdsLogsGoThroughOurLogger) {
    std::ostringstream captured;
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(captured);
    auto previous = spdlog::default_logger();
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("test", sink));
    const std::string bad = write("<dds><profiles><participant profile_name='x'><rtps><nonsense/>");
    lit::wire::Options o;
    o.domain = 232, o.fastdds_profiles = bad;
    EXPECT_THROW(lit::wire::Participant::create(o), std::exception);
    lit::wire::flush_vendor_logs();
    spdlog::set_default_logger(previous);
    const std::string text = captured.str();
    EXPECT_NE(text.find("fastdds ["), std::string::npos) << text;
    EXPECT_EQ(text.find("\033["), std::string::npos) << text;  // no terminal colour codes
}

TEST_F(ServerConfig, TheShippedConfigsLoad) {
    for (const char* p : {"configs/server.yaml", "configs/server_secure.yaml"}) {
        if (!fs::exists(p)) continue;
        SCOPED_TRACE(p);
        const auto o = load_server_options(p);
        EXPECT_GE(o.batching.max_batch_size, 1);
    }
    const auto o = load_server_options("configs/server.yaml");  // the values docs/serving.md documents
    EXPECT_EQ(o.batching.max_batch_size, 16);
    EXPECT_EQ(o.batching.max_queue_delay, std::chrono::microseconds(100));
    EXPECT_EQ(o.batching.max_queue_size, 256u);
    EXPECT_EQ(o.preparing.threads, 2);
    EXPECT_EQ(o.preparing.max_per_client, 32u);
    EXPECT_EQ(o.engine_threads, 1);  // not auto: docs/performance.md, "Precision and pinning"
}

}  // namespace
