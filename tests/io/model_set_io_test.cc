// model_set.json and steps/phi_k.json: save/load round trips, and bad files refused with a
// LoadError (never another exception, never a huge allocation) naming the file and the field.
// Also the from-memory entry points of the other loaders against their file versions.

#include "powerflex/io/model_set_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>

#include "io_test_helpers.h"
#include "powerflex/core/adp.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::io {
namespace {

using ::powerflex::test::DataPath;
using ::powerflex::test::LoadErrorMessage;
using ::testing::HasSubstr;
using ::testing::StartsWith;

const std::string kCfg(64, 'c');
const std::string kCyc(64, 'e');

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Two flexible steps of 3-4-1 networks with distinct, exactly representable parameters.
AdpModelSet MakeSet() {
  AdpModelSet set(Mode::kFlexible, 2, false, 10.0);
  for (int k = 0; k < 2; ++k) {
    Mlp net(3, {4});
    Eigen::VectorXd p(net.num_params());
    for (Eigen::Index i = 0; i < p.size(); ++i) p(i) = 0.25 * static_cast<double>(i - 10 + k);
    net.SetParams(p);
    MlpNormalization n;
    n.input_offset = Eigen::Vector3d(0.5, -0.5, 0.6);
    n.input_scale = Eigen::Vector3d(3.5, 2.5, 0.1);
    n.output_offset = 40.0 + k;
    n.output_scale = 8.0;
    net.set_normalization(n);
    FitSummary f;
    f.iterations = 12 + k;
    f.termination = FitSummary::Termination::kMuLimit;
    f.train_rmse = 0.5;
    f.effective_params = 9.75;
    set.Set(k, std::move(net), f);
  }
  return set;
}

class ModelSetIoTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::MakeTempDir("powerflex-model-set-io"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // The saved model set as JSON, edited by `edit`, written back and loaded; the LoadError
  // message with the path replaced by "FILE".
  template <typename Edit>
  std::string ErrorForSetEdit(Edit edit) {
    const std::string path = dir_ + "/model_set.json";
    SaveModelSetJson(path, MakeSet(), kCfg, kCyc);
    nlohmann::json j = nlohmann::json::parse(ReadText(path));
    edit(j);
    test::WriteFile(dir_, "model_set.json", j.dump());
    const std::string msg = LoadErrorMessage([&] { LoadModelSetJson(path, kCfg, kCyc); });
    return msg.rfind(path, 0) == 0 ? "FILE" + msg.substr(path.size()) : msg;
  }

  std::string dir_;
};

TEST_F(ModelSetIoTest, SetRoundTripIsExact) {
  const AdpModelSet set = MakeSet();
  const std::string path = dir_ + "/model_set.json";
  SaveModelSetJson(path, set, kCfg, kCyc);
  const AdpModelSet back = LoadModelSetJson(path, kCfg, kCyc);
  EXPECT_EQ(ModelSetDigest(back), ModelSetDigest(set));
  ASSERT_EQ(back.steps(), 2);
  EXPECT_EQ(back.mode(), Mode::kFlexible);
  EXPECT_FALSE(back.clamp_nonnegative());
  EXPECT_EQ(back.log_scale_g(), 10.0);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(back.net(k).params(), set.net(k).params());
    EXPECT_EQ(back.net(k).layer_sizes(), (std::vector<int>{3, 4, 1}));
    EXPECT_EQ(back.net(k).normalization().output_offset, 40.0 + k);
    EXPECT_EQ(back.fit(k).iterations, 12 + k);
    EXPECT_EQ(back.fit(k).termination, FitSummary::Termination::kMuLimit);
    EXPECT_TRUE(std::isnan(back.fit(k).holdout_rmse));  // NaN is written as null
  }
  // The same text through the from-memory entry point gives the same models.
  EXPECT_EQ(ModelSetDigest(ParseModelSetJson(ReadText(path), "mem", kCfg, kCyc)),
            ModelSetDigest(set));
}

TEST_F(ModelSetIoTest, StepRoundTripIsExact) {
  const AdpModelSet set = MakeSet();
  const std::string path = dir_ + "/phi_1.json";
  SaveModelStepJson(path, set, 1, kCfg, kCyc);
  const ModelStepFile f = LoadModelStepJson(path, kCfg, kCyc);
  EXPECT_EQ(f.mode, Mode::kFlexible);
  EXPECT_EQ(f.steps, 2);
  EXPECT_FALSE(f.clamp_nonnegative);
  EXPECT_EQ(f.log_scale_g, 10.0);
  EXPECT_EQ(f.step, 1);
  EXPECT_EQ(f.net.params(), set.net(1).params());
  EXPECT_EQ(f.net.normalization().input_scale, set.net(1).normalization().input_scale);
  EXPECT_EQ(f.fit.iterations, 13);
  EXPECT_EQ(f.fit.effective_params, 9.75);
}

TEST_F(ModelSetIoTest, StepFileIsNotASetFile) {
  const std::string path = dir_ + "/phi_0.json";
  SaveModelStepJson(path, MakeSet(), 0, kCfg, kCyc);
  EXPECT_THAT(LoadErrorMessage([&] { LoadModelSetJson(path, kCfg, kCyc); }),
              HasSubstr("not a powerflex model set (field 'format')"));
  EXPECT_THAT(LoadErrorMessage([&] { LoadModelStepJson(path, kCfg, std::string(64, '0')); }),
              HasSubstr("trained for another drive cycle"));
}

TEST_F(ModelSetIoTest, MissingFile) {
  EXPECT_EQ(LoadErrorMessage([&] { LoadModelSetJson(dir_ + "/none.json", kCfg, kCyc); }),
            dir_ + "/none.json: cannot open");
}

// Before the typed field reads, these escaped as nlohmann::json::type_error (not LoadError).
TEST_F(ModelSetIoTest, WrongTypesAreLoadErrors) {
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["config_digest"] = 5; }),
            "FILE: field 'config_digest' must be a string");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["mode"] = nullptr; }),
            "FILE: field 'mode' must be a string");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["fit"]["termination"] = 1; }),
            "FILE: models[0].fit: field 'termination' must be a string");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][1] = "x"; }),
            "FILE: models[1]: expected a JSON object");
}

// Before, 1e300 went through get<int> (a float-to-int conversion out of range: undefined).
TEST_F(ModelSetIoTest, NonIntegersAreRefusedNotConverted) {
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["step"] = 1e300; }),
            "FILE: models[0]: field 'step' must be an integer in [0, 1]");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["fit"]["iterations"] = 2.5; }),
            "FILE: models[0].fit: field 'iterations' must be an integer in [0, 2147483647]");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["layer_sizes"][1] = 4.0; }),
            "FILE: models[0]: layer_sizes[1] must be an integer in [1, 4096]");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["steps"] = 18446744073709551615ULL; }),
            "FILE: field 'steps' must be an integer in [1, 10000000]");
  // nlohmann reads 0 as an unsigned integer; the lower bound still applies (the fuzzer found a
  // step file with "steps": 0 that loaded).
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["steps"] = 0; }),
            "FILE: field 'steps' must be an integer in [1, 10000000]");
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["fit"]["iterations"] = -1; }),
            "FILE: models[0].fit: field 'iterations' must be an integer in [0, 2147483647]");
}

// Before, the network was allocated from layer_sizes before the parameter count was checked:
// a few bytes could ask for gigabytes.
TEST_F(ModelSetIoTest, ParameterCountCheckedBeforeAllocation) {
  // [3, 4096, 4096, 1]: 4096 * (3 + 1) + 4096 * (4096 + 1) + 1 * (4096 + 1) = 16801793.
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) {
              j["models"][0]["layer_sizes"] = {3, 4096, 4096, 1};
            }),
            "FILE: models[0]: params has 21 values, layer_sizes need 16801793");
}

TEST_F(ModelSetIoTest, CorruptedParamsFailTheDigest) {
  EXPECT_EQ(ErrorForSetEdit([](nlohmann::json& j) { j["models"][0]["params"][0] = 1.0; }),
            "FILE: model_digest does not match the stored models (corrupted file)");
}

// A step file of a 10^7-step horizon (tests/fuzz/regressions/model_step_json/ok-steps-1e7.json)
// loads within 256 MB of address space beyond what the process holds: nothing is allocated per
// declared step (the checksum check once built a 10^7-step scratch set, 1.2 GB; found by
// fuzz_model_step_json's malloc limit). Run in a child with RLIMIT_AS; not under ASan, whose
// shadow memory needs more address space than any such limit.
TEST(ModelStepMemoryTest, HugeHorizonStepFileLoadsInLittleMemory) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "ASan reserves terabytes of address space";
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  GTEST_SKIP() << "ASan reserves terabytes of address space";
#endif
#endif
  const std::string path = std::string(POWERFLEX_SOURCE_DIR) +
                           "/tests/fuzz/regressions/model_step_json/ok-steps-1e7.json";
  const std::string text = [&] {
    std::ifstream f(path);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }();
  ASSERT_FALSE(text.empty()) << path;
  long vm_kb = 0;
  {
    std::ifstream status("/proc/self/status");
    std::string line;
    while (std::getline(status, line)) {
      if (line.rfind("VmSize:", 0) == 0) vm_kb = std::stol(line.substr(7));
    }
  }
  ASSERT_GT(vm_kb, 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    struct rlimit lim {};
    lim.rlim_cur = lim.rlim_max = static_cast<rlim_t>(vm_kb + 256 * 1024) * 1024;
    if (setrlimit(RLIMIT_AS, &lim) != 0) _exit(3);
    try {
      const ModelStepFile f = ParseModelStepJson(
          text, path, "b9c89fc2f6a6e858cf339790c83f566fa37886414f483bafdfbc328c8dbb64ad",
          "bbfde5ea7e61c072679888db8130a3400b5aa860e22fca1c8b18f0b582a13b7c");
      _exit(f.steps == 10000000 ? 0 : 2);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "child: %s\n", e.what());
      _exit(1);
    }
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status)) << "the child died by signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 0) << "1: refused or out of memory, 2: wrong steps, 3: setrlimit";
}

TEST(FromMemoryTest, CycleTextGivesTheSameCycleAsTheFile) {
  const std::string path = DataPath("ngsim_i80_platoon_lane1.csv");
  CycleLoadOptions options;
  options.vehicle = 2;
  options.resample_dt_s = 1.0;
  const DriveCycle a = LoadDriveCycleCsv(path, options);
  const DriveCycle b = ParseDriveCycleCsv(ReadText(path), "mem/platoon.csv", options);
  EXPECT_EQ(b.speed_mps, a.speed_mps);
  EXPECT_EQ(b.time_step_s, a.time_step_s);
  EXPECT_EQ(b.name, "platoon#v2");  // the stem of the source name
  EXPECT_THAT(LoadErrorMessage([] { ParseDriveCycleCsv("time_s,speed_mps\n0,1\n", "mem/x.csv"); }),
              StartsWith("mem/x.csv: 1 data row(s)"));
}

TEST(FromMemoryTest, EngineTextGivesTheSameDataAsTheFiles) {
  const std::string fuel = DataPath("fc_prius_jpn_fuel_map.csv");
  const std::string curve = DataPath("fc_prius_jpn_max_torque.csv");
  const EngineMapData a = LoadEngineMapData(fuel, curve);
  const EngineMapData b =
      ParseEngineMapData(ReadText(fuel), "mem/fuel", ReadText(curve), "mem/curve");
  EXPECT_EQ(b.speed_rad_s, a.speed_rad_s);
  EXPECT_EQ(b.torque_Nm, a.torque_Nm);
  EXPECT_EQ(b.fuel_g_s, a.fuel_g_s);
  EXPECT_EQ(b.full_load_torque_Nm, a.full_load_torque_Nm);
  EXPECT_THAT(
      LoadErrorMessage([&] { ParseEngineMapData(ReadText(fuel), "mem/fuel", "", "mem/curve"); }),
      StartsWith("mem/curve: file is empty"));
}

}  // namespace
}  // namespace powerflex::io
