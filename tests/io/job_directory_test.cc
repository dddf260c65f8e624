// io::JobDirectory: checkpoints back with their digests only, a refused one set aside with
// everything below it, leftover temporaries removed, fits.csv keeping only whole rows of the
// resumed steps.
#include "powerflex/io/job_directory.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "test_util.h"

namespace powerflex::io {
namespace {

namespace fs = std::filesystem;

AdpModelSet SetWith(std::initializer_list<int> steps) {
  AdpModelSet set(Mode::kFixed, 5);
  for (int k : steps) {
    Mlp net(1, {3});
    net.InitializeNguyenWidrow(static_cast<std::uint64_t>(k) + 1);
    FitSummary fit;
    fit.train_rmse = 0.1 * k;
    set.Set(k, net, fit);
  }
  return set;
}

TEST(JobDirectoryTest, CheckpointsComeBackDownToTheFirstGapAndOnlyWithTheirDigests) {
  const std::string d = test::MakeTempDir("pf-jobdir");
  JobDirectory dir(d, std::string(64, 'a'), std::string(64, 'b'));
  ASSERT_TRUE(fs::is_directory(d + "/steps"));
  const AdpModelSet trained = SetWith({4, 3, 1});
  for (int k : {4, 3, 1}) dir.SaveCheckpoint(trained, k);
  std::ofstream(dir.CheckpointPath(2) + ".tmp") << "{\"torn";
  AdpModelSet back(Mode::kFixed, 5);
  const ResumedSteps r = dir.LoadCheckpoints(&back);
  EXPECT_EQ(r.steps, 2);  // 4 and 3; 2 is missing, so 1 was made from a lost phi_2
  EXPECT_TRUE(r.refused.empty());
  EXPECT_EQ(back.net(4).params(), trained.net(4).params());
  EXPECT_EQ(back.net(3).params(), trained.net(3).params());
  EXPECT_FALSE(back.Has(1));
  EXPECT_FALSE(fs::exists(dir.CheckpointPath(1)));            // below the gap: removed
  EXPECT_FALSE(fs::exists(dir.CheckpointPath(2) + ".tmp"));   // a torn write: removed
  // Another job's digests: refused, renamed, reported with its path.
  JobDirectory other(d, std::string(64, 'c'), std::string(64, 'b'));
  AdpModelSet none(Mode::kFixed, 5);
  const ResumedSteps o = other.LoadCheckpoints(&none);
  EXPECT_EQ(o.steps, 0);
  ASSERT_EQ(o.refused.size(), 1u);
  EXPECT_EQ(o.refused[0].step, 4);
  EXPECT_NE(o.refused[0].why.find(dir.CheckpointPath(4)), std::string::npos) << o.refused[0].why;
  EXPECT_TRUE(fs::exists(dir.CheckpointPath(4) + ".corrupt"));
  EXPECT_FALSE(fs::exists(dir.CheckpointPath(3)));  // below the refused one
  fs::remove_all(d);
}

TEST(JobDirectoryTest, FitsKeepTheWholeRowsOfTheResumedSteps) {
  const std::string d = test::MakeTempDir("pf-jobdir-fits");
  JobDirectory dir(d, std::string(64, 'a'), std::string(64, 'b'));
  {
    std::ofstream f(d + "/fits.csv");
    f << "header\n4,row4\n3,row3\n2,row2\nx,junk\n1,torn";  // no newline: torn
  }
  dir.OpenFits(SetWith({4, 3, 1}));  // 2 is not resumed; 1's row is torn
  AdpStepReport r;
  r.step = 0;
  dir.AppendFit(r);
  dir.CloseFits();
  const std::string text = test::ReadFile(d + "/fits.csv");
  std::istringstream in(text);
  std::string header, a, b, c, rest;
  std::getline(in, header);
  std::getline(in, a);
  std::getline(in, b);
  std::getline(in, c);
  EXPECT_EQ(header.rfind("step,samples,dropped,", 0), 0u) << header;
  EXPECT_EQ(a, "4,row4");
  EXPECT_EQ(b, "3,row3");
  EXPECT_EQ(c.substr(0, 2), "0,");
  EXPECT_FALSE(std::getline(in, rest));
  fs::remove_all(d);
}

}  // namespace
}  // namespace powerflex::io
