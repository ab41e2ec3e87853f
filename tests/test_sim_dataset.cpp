// test_sim_dataset: collected demonstrations read back with HDF5 in LIBERO's layout (keys, shapes, types,
// attributes), and only successful ones are kept.
#include "collect.h"
#include "dataset.h"
#include "tasks.h"

#include <H5Cpp.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>

namespace {

using namespace lit::sim;
namespace fs = std::filesystem;

std::vector<hsize_t> dims(const H5::DataSet& ds) {
    H5::DataSpace s = ds.getSpace();
    std::vector<hsize_t> d(s.getSimpleExtentNdims());
    s.getSimpleExtentDims(d.data());
    return d;
}

std::string str_attr(const H5::Group& g, const std::string& name) {
    H5::Attribute a = g.openAttribute(name);
    std::string v;
    a.read(a.getStrType(), v);
    return v;
}

long long_attr(const H5::Group& g, const std::string& name) {
    long v = 0;
    g.openAttribute(name).read(H5::PredType::NATIVE_LONG, &v);
    return v;
}

TEST(SimDataset, LiberoLayoutReadsBack) {
    const int S = 16;
    fs::path dir = fs::temp_directory_path() / ("lit_sim_ds_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    std::string path = (dir / "goal_red_cube_plate_demo.hdf5").string();
    const Task& task = find_task("goal_red_cube_plate");
    {
        Env env(S);
        DatasetWriter w(path, task, {{"env_name", "lit-sim"}});
        int attempts = collect_demos(env, task, 2, 0, w);
        EXPECT_EQ(attempts, 2);  // the scripted expert succeeds on both layouts: nothing to retry
        EXPECT_EQ(w.demos(), 2);
    }
    H5::H5File f(path, H5F_ACC_RDONLY);
    H5::Group data = f.openGroup("data");
    auto info = nlohmann::json::parse(str_attr(data, "problem_info"));
    EXPECT_EQ(info["language_instruction"], task.instruction);
    EXPECT_EQ(nlohmann::json::parse(str_attr(data, "env_args"))["env_name"], "lit-sim");
    EXPECT_EQ(long_attr(data, "num_demos"), 2);
    EXPECT_NE(str_attr(data, "image_convention").find("upright"), std::string::npos);
    long total = 0;
    for (int i = 0; i < 2; ++i) {
        H5::Group demo = data.openGroup("demo_" + std::to_string(i));
        H5::Group obs = demo.openGroup("obs");
        hsize_t T = dims(demo.openDataSet("actions"))[0];
        EXPECT_GT(T, 20u);
        total += long(T);
        EXPECT_EQ(long_attr(demo, "num_samples"), long(T));
        for (const char* cam : {"agentview_rgb", "eye_in_hand_rgb"}) {
            H5::DataSet ds = obs.openDataSet(cam);
            EXPECT_EQ(dims(ds), (std::vector<hsize_t>{T, S, S, 3})) << cam;
            EXPECT_EQ(ds.getDataType(), H5::PredType::NATIVE_UINT8) << cam;
        }
        for (auto [name, w] : std::vector<std::pair<const char*, hsize_t>>{
                 {"ee_pos", 3}, {"ee_ori", 3}, {"ee_states", 6}, {"gripper_states", 2}, {"joint_states", 7}})
            EXPECT_EQ(dims(obs.openDataSet(name)), (std::vector<hsize_t>{T, w})) << name;
        EXPECT_EQ(dims(demo.openDataSet("actions")), (std::vector<hsize_t>{T, 7}));
        EXPECT_EQ(dims(demo.openDataSet("robot_states")), (std::vector<hsize_t>{T, 9}));
        EXPECT_EQ(dims(demo.openDataSet("states"))[0], T);
        // ee_states = ee_pos + ee_ori; the last step succeeds
        std::vector<float> pos(T * 3), ee(T * 6), act(T * 7);
        obs.openDataSet("ee_pos").read(pos.data(), H5::PredType::NATIVE_FLOAT);
        obs.openDataSet("ee_states").read(ee.data(), H5::PredType::NATIVE_FLOAT);
        demo.openDataSet("actions").read(act.data(), H5::PredType::NATIVE_FLOAT);
        for (hsize_t t = 0; t < T; ++t)
            for (int k = 0; k < 3; ++k) EXPECT_EQ(ee[t * 6 + k], pos[t * 3 + k]);
        for (hsize_t t = 0; t < T; ++t) EXPECT_LE(std::abs(act[t * 7 + 6]), 1.0f);  // gripper command in [-1, 1]
        std::vector<uint8_t> rewards(T), dones(T);
        demo.openDataSet("rewards").read(rewards.data(), H5::PredType::NATIVE_UINT8);
        demo.openDataSet("dones").read(dones.data(), H5::PredType::NATIVE_UINT8);
        EXPECT_EQ(rewards.back(), 1);
        EXPECT_EQ(dones.back(), 1);
        EXPECT_EQ(rewards.front(), 0);
    }
    EXPECT_EQ(long_attr(data, "total"), total);
    f.close();
    fs::remove_all(dir);
}

TEST(SimDataset, FailedAttemptsAreNotKeptAndAttemptsAreBounded) {
    fs::path dir = fs::temp_directory_path() / ("lit_sim_ds_fail_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string path = (dir / "short_demo.hdf5").string();
    Task task = find_task("goal_red_cube_plate");
    task.max_steps = 5;  // no pick-and-place finishes in 5 steps: every attempt fails
    int attempts = 0;
    {
        Env env(16);
        DatasetWriter w(path, task, {{"env_name", "lit-sim"}});
        attempts = collect_demos(env, task, 2, 0, w);
        EXPECT_EQ(w.demos(), 0);
    }
    EXPECT_EQ(attempts, 6);  // at most 3x the demonstrations asked for, then it gives up
    H5::H5File f(path, H5F_ACC_RDONLY);
    H5::Group data = f.openGroup("data");
    EXPECT_EQ(long_attr(data, "num_demos"), 0);
    EXPECT_FALSE(data.nameExists("demo_0"));  // a failed attempt's steps are never written
    f.close();
    fs::remove_all(dir);
}

// every grasp slips: each kept demonstration closes on nothing, opens again and only then lifts the object
TEST(SimDataset, SlipsTeachRegrasping) {
    fs::path dir = fs::temp_directory_path() / ("lit_sim_ds_slip_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const std::string path = (dir / "slip_demo.hdf5").string();
    const Task& task = find_task("goal_red_cube_bowl");
    {
        Env env(16);
        DatasetWriter w(path, task, {{"env_name", "lit-sim"}});
        collect_demos(env, task, 2, 0, w, 1.0);
        ASSERT_EQ(w.demos(), 2);  // the expert recovers (the object slipped once a grasp; a later grasp held)
    }
    H5::H5File f(path, H5F_ACC_RDONLY);
    for (int i = 0; i < 2; ++i) {
        H5::Group demo = f.openGroup("data/demo_" + std::to_string(i));
        const hsize_t T = dims(demo.openDataSet("actions"))[0];
        std::vector<float> act(T * 7), fingers(T * 2);
        demo.openDataSet("actions").read(act.data(), H5::PredType::NATIVE_FLOAT);
        demo.openGroup("obs").openDataSet("gripper_states").read(fingers.data(), H5::PredType::NATIVE_FLOAT);
        int closings = 0, empty_closes = 0;
        for (hsize_t t = 1; t < T; ++t) {
            closings += act[t * 7 + 6] > 0 && act[(t - 1) * 7 + 6] < 0;
            // fingers fully closed (nothing between them) and then told to open: a regrasp
            empty_closes += fingers[t * 2] > 0.037f && act[(t - 1) * 7 + 6] > 0 && act[t * 7 + 6] < 0;
        }
        EXPECT_GE(closings, 2) << "demo " << i;
        EXPECT_GE(empty_closes, 1) << "demo " << i;
    }
    f.close();
    fs::remove_all(dir);
}

// a driver climbing straight up with the gripper open, for takeover collection
struct Climber : Planner {
    int calls = 0;
    static constexpr Action up{0, 0, 1, 0, 0, 0, -1};
    void reset(const Episode&) override {}
    std::vector<Action> plan(const Obs&, const std::string&) override {
        ++calls;
        return std::vector<Action>(8, up);
    }
};

// takeover demonstrations: the driver's steps run but are not recorded; the expert's, from wherever the driver
// left the robot, are (the first recorded states start higher than any plain demonstration's)
TEST(SimDataset, TakeoverRecordsOnlyTheExpertsSteps) {
    fs::path dir = fs::temp_directory_path() / ("lit_sim_ds_takeover_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const Task& task = find_task("goal_red_cube_bowl");
    Climber climber;
    const Takeover takeover{&climber, 4, 0.1, 8};  // switch within the first 30 steps
    auto first_heights = [&](const std::string& path, const Takeover* t) {
        {
            Env env(16);
            DatasetWriter w(path, task, {{"env_name", "lit-sim"}});
            collect_demos(env, task, 4, 0, w, 0.0, t);
            EXPECT_EQ(w.demos(), 4);
        }
        H5::H5File f(path, H5F_ACC_RDONLY);
        std::vector<float> z;
        for (int i = 0; i < 4; ++i) {
            H5::Group demo = f.openGroup("data/demo_" + std::to_string(i));
            const hsize_t T = dims(demo.openDataSet("actions"))[0];
            std::vector<float> act(T * 7), pos(T * 3);
            demo.openDataSet("actions").read(act.data(), H5::PredType::NATIVE_FLOAT);
            demo.openGroup("obs").openDataSet("ee_pos").read(pos.data(), H5::PredType::NATIVE_FLOAT);
            for (hsize_t s = 0; s < T; ++s)
                EXPECT_FALSE(std::equal(Climber::up.begin(), Climber::up.end(), &act[s * 7])) << "demo " << i << " step " << s;
            z.push_back(pos[2]);
        }
        return z;
    };
    const auto plain = first_heights((dir / "plain.hdf5").string(), nullptr);
    const auto taken = first_heights((dir / "takeover.hdf5").string(), &takeover);
    EXPECT_GT(climber.calls, 0);
    const float highest_plain = *std::max_element(plain.begin(), plain.end());
    int raised = 0;
    for (float z : taken) raised += z > highest_plain + 0.02f;
    EXPECT_GE(raised, 2);  // the climber ran 4-28 steps before the expert took over, in most attempts
    fs::remove_all(dir);
}

}  // namespace
