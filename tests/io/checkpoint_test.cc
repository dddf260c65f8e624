// Checkpoints of the coordinator (io::SaveModelStepJson / LoadModelStepJson): they round-trip
// exactly, and a torn, corrupted or foreign file is refused with a message naming it, never
// loaded.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "io_test_helpers.h"
#include "powerflex/core/adp.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/model_set_io.h"

namespace powerflex {
namespace {

// A set of 3 steps whose step 1 holds a 3-4-1 network with distinct, non-round parameters.
AdpModelSet SetWithStepOne() {
  AdpModelSet set(Mode::kFlexible, 3, true, 0.0);
  Mlp net(3, {4});
  Eigen::VectorXd p(net.num_params());
  for (Eigen::Index i = 0; i < p.size(); ++i) p(i) = 0.1 * static_cast<double>(i) - 1.0 / 3.0;
  net.SetParams(p);
  MlpNormalization n;
  n.input_offset = Eigen::Vector3d(0.5, -0.25, 0.6);
  n.input_scale = Eigen::Vector3d(2.0, 4.0, 10.0 / 3.0);
  n.output_offset = 12.5;
  n.output_scale = 7.0 / 9.0;
  net.set_normalization(n);
  FitSummary f;
  f.iterations = 17;
  f.termination = FitSummary::Termination::kParamChange;
  f.train_rmse = 0.123;
  f.holdout_rmse = 0.456;
  f.effective_params = 9.5;
  set.Set(1, net, f);
  return set;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class Checkpoint : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::MakeTempDir("pf-ckpt");
    path_ = dir_ + "/phi_1.json";
    io::SaveModelStepJson(path_, set_, 1, "cfg", "cyc");
  }
  AdpModelSet Fresh() const { return AdpModelSet(Mode::kFlexible, 3, true, 0.0); }
  std::string LoadError(const std::string& path) {
    AdpModelSet back = Fresh();
    const std::string msg =
        test::LoadErrorMessage([&] { io::LoadModelStepJson(path, "cfg", "cyc", 1, &back); });
    EXPECT_FALSE(back.Has(1)) << "a refused checkpoint must leave the set unchanged";
    return msg;
  }
  std::string dir_;
  std::string path_;
  AdpModelSet set_ = SetWithStepOne();
};

TEST_F(Checkpoint, RoundTripsBitExactly) {
  AdpModelSet back = Fresh();
  io::LoadModelStepJson(path_, "cfg", "cyc", 1, &back);
  ASSERT_TRUE(back.Has(1));
  EXPECT_FALSE(back.Has(0));
  EXPECT_FALSE(back.Has(2));
  EXPECT_EQ(back.net(1).params(), set_.net(1).params());  // exact, not approximately
  EXPECT_EQ(back.net(1).normalization().input_scale, set_.net(1).normalization().input_scale);
  EXPECT_EQ(back.net(1).normalization().output_scale, set_.net(1).normalization().output_scale);
  EXPECT_EQ(back.fit(1).iterations, 17);
  EXPECT_EQ(back.fit(1).effective_params, 9.5);
  EXPECT_EQ(io::StepChecksum(back, 1), io::StepChecksum(set_, 1));
  EXPECT_FALSE(std::filesystem::exists(path_ + ".tmp")) << "the temp file is renamed away";
}

TEST_F(Checkpoint, ChecksumCoversParametersAndFit) {
  const std::string base = io::StepChecksum(set_, 1);
  AdpModelSet other = SetWithStepOne();
  Eigen::VectorXd p = other.net(1).params();
  p(3) = std::nextafter(p(3), 1.0);  // one ulp
  Mlp net = other.net(1);
  net.SetParams(p);
  FitSummary f = other.fit(1);
  other.Set(1, net, f);
  EXPECT_NE(io::StepChecksum(other, 1), base);
  AdpModelSet fit_changed = SetWithStepOne();
  f = fit_changed.fit(1);
  f.iterations = 18;
  fit_changed.Set(1, fit_changed.net(1), f);
  EXPECT_NE(io::StepChecksum(fit_changed, 1), base);
}

TEST_F(Checkpoint, TornFileIsRefused) {
  const std::string text = ReadAll(path_);
  for (std::size_t cut : {std::size_t{0}, text.size() / 3, text.size() - 3}) {
    const std::string torn = test::WriteFile(dir_, "torn.json", text.substr(0, cut));
    const std::string msg = LoadError(torn);
    EXPECT_NE(msg.find(torn), std::string::npos) << msg;
  }
}

TEST_F(Checkpoint, CorruptedDigitIsRefusedByChecksum) {
  std::string text = ReadAll(path_);
  // Change one digit inside the parameter array: still valid JSON, still the right shape.
  const std::size_t params = text.find("\"params\":[");
  ASSERT_NE(params, std::string::npos);
  std::size_t digit = text.find_first_of("123456789", params + 12);
  ASSERT_NE(digit, std::string::npos);
  text[digit] = text[digit] == '9' ? '8' : static_cast<char>(text[digit] + 1);
  const std::string bad = test::WriteFile(dir_, "bad.json", text);
  const std::string msg = LoadError(bad);
  EXPECT_NE(msg.find("checksum mismatch"), std::string::npos) << msg;
  EXPECT_NE(msg.find(bad), std::string::npos) << msg;
}

TEST_F(Checkpoint, MissingChecksumIsRefused) {
  std::string text = ReadAll(path_);
  const std::size_t at = text.find("\"checksum\"");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, 10, "\"chucksum\"");
  EXPECT_NE(LoadError(test::WriteFile(dir_, "nock.json", text)).find("missing field 'checksum'"),
            std::string::npos);
}

TEST_F(Checkpoint, ForeignCheckpointsAreRefused) {
  AdpModelSet back = Fresh();
  std::string msg = test::LoadErrorMessage([&] { io::LoadModelStepJson(path_, "other", "cyc", 1, &back); });
  EXPECT_NE(msg.find("another config"), std::string::npos) << msg;
  msg = test::LoadErrorMessage([&] { io::LoadModelStepJson(path_, "cfg", "other", 1, &back); });
  EXPECT_NE(msg.find("another drive cycle"), std::string::npos) << msg;
  msg = test::LoadErrorMessage([&] { io::LoadModelStepJson(path_, "cfg", "cyc", 2, &back); });
  EXPECT_NE(msg.find("holds step 1, expected step 2"), std::string::npos) << msg;
  AdpModelSet fixed(Mode::kFixed, 3, true, 0.0);
  msg = test::LoadErrorMessage([&] { io::LoadModelStepJson(path_, "cfg", "cyc", 1, &fixed); });
  EXPECT_NE(msg.find("another job"), std::string::npos) << msg;
  AdpModelSet longer(Mode::kFlexible, 4, true, 0.0);
  msg = test::LoadErrorMessage([&] { io::LoadModelStepJson(path_, "cfg", "cyc", 1, &longer); });
  EXPECT_NE(msg.find("another job"), std::string::npos) << msg;
  EXPECT_FALSE(back.Has(1));
}

TEST_F(Checkpoint, OverwriteReplacesTheFileWhole) {
  AdpModelSet other = SetWithStepOne();
  FitSummary f = other.fit(1);
  f.iterations = 99;
  other.Set(1, other.net(1), f);
  io::SaveModelStepJson(path_, other, 1, "cfg", "cyc");
  AdpModelSet back = Fresh();
  io::LoadModelStepJson(path_, "cfg", "cyc", 1, &back);
  EXPECT_EQ(back.fit(1).iterations, 99);
}

}  // namespace
}  // namespace powerflex
