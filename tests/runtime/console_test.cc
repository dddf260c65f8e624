// Progress output (powerflex/runtime/console.h): mode choice, the human line, the JSON lines.
#include "powerflex/runtime/console.h"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace powerflex::runtime {
namespace {

std::vector<nlohmann::json> JsonLines(const std::string& text) {
  std::vector<nlohmann::json> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) out.push_back(nlohmann::json::parse(line));  // throws if not
  return out;
}

TEST(ProgressTest, ModeChoice) {
  EXPECT_EQ(ChooseOutputMode(false, false, true), OutputMode::kTerminal);
  EXPECT_EQ(ChooseOutputMode(false, false, false), OutputMode::kPlain);
  EXPECT_EQ(ChooseOutputMode(true, false, true), OutputMode::kQuiet);
  EXPECT_EQ(ChooseOutputMode(true, true, true), OutputMode::kJson);
  EXPECT_EQ(ChooseOutputMode(false, true, false), OutputMode::kJson);
}

TEST(ProgressTest, HumanLine) {
  // 5 of 20 with a 20-wide bar: 5 '#' then 15 '.'.
  EXPECT_EQ(Reporter::FormatHuman({"reachable_sets", 5, 20, "step 15"}, 2.0, 6.0, true),
            "reachable sets: 5/20 [#####...............] 2.0 s, ~6 s left; step 15");
  EXPECT_EQ(Reporter::FormatHuman({"dp", 0, 8, ""}, 0.0, std::nan(""), false), "dp: 0/8 0.0 s");
  EXPECT_EQ(Reporter::FormatHuman({"kappa", 0, 0, "fitting"}, 1.0, 2.0, true), "kappa: fitting");
}

TEST(ProgressTest, JsonLinesHoldTheDocumentedFields) {
  Reporter r(OutputMode::kJson, "solve");
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  for (int done = 0; done <= 50; ++done) r.Progress({"dp", done, 50, "m"});
  r.Progress({"adp", 0, 10, ""});
  r.Summary({{"fuel_g", 1.5}}, 3);
  const std::string out = ::testing::internal::GetCapturedStdout();
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(err, "");
  const std::vector<nlohmann::json> lines = JsonLines(out);
  ASSERT_GE(lines.size(), 4u);  // first and last of dp, first of adp, summary
  ASSERT_LE(lines.size(), 53u);
  for (std::size_t i = 0; i + 1 < lines.size(); ++i) {
    const nlohmann::json& j = lines[i];
    EXPECT_EQ(j.at("event"), "progress");
    EXPECT_EQ(j.at("role"), "solve");
    for (const char* key : {"phase", "done", "total", "elapsed_s", "eta_s", "message"}) {
      EXPECT_TRUE(j.contains(key)) << key << " in " << j.dump();
    }
  }
  EXPECT_EQ(lines[0].at("phase"), "dp");
  EXPECT_EQ(lines[0].at("done"), 0);
  EXPECT_TRUE(lines[0].at("eta_s").is_null());  // nothing done yet: no estimate
  const nlohmann::json& last_dp = lines[lines.size() - 3];
  EXPECT_EQ(last_dp.at("phase"), "dp");
  EXPECT_EQ(last_dp.at("done"), 50);
  EXPECT_EQ(last_dp.at("eta_s"), 0.0);  // all done: nothing left
  EXPECT_EQ(lines[lines.size() - 2].at("phase"), "adp");
  const nlohmann::json& summary = lines.back();
  EXPECT_EQ(summary.at("event"), "summary");
  EXPECT_EQ(summary.at("exit_code"), 3);
  EXPECT_EQ(summary.at("summary").at("fuel_g"), 1.5);
}

// A resumed job's first event already counts the checkpointed steps: the estimate must come
// from this run's rate, so there is none before this run has done anything (the old estimate,
// elapsed * left / done, said "~0 s left" at once).
TEST(ProgressTest, ResumedPhaseHasNoEstimateBeforeItsOwnWork) {
  Reporter r(OutputMode::kJson, "coordinator");
  ::testing::internal::CaptureStdout();
  r.Progress({"training", 40, 50, "resumed"});
  const std::vector<nlohmann::json> lines = JsonLines(::testing::internal::GetCapturedStdout());
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0].at("done"), 40);
  EXPECT_TRUE(lines[0].at("eta_s").is_null()) << lines[0].dump();
}

// The estimate the reporter and the coordinator's progress messages share: this run's rate
// times what is left (a resumed job of 10 steps, 4 from checkpoints, 2 done in 30 s: 4 left).
TEST(ProgressTest, EtaIsThisRunsRateTimesWhatIsLeft) {
  EXPECT_DOUBLE_EQ(EtaSeconds(30.0, 2, 10 - 4 - 2), 60.0);
  EXPECT_DOUBLE_EQ(EtaSeconds(30.0, 2, 0), 0.0);
  EXPECT_TRUE(std::isnan(EtaSeconds(5.0, 0, 6)));
}

TEST(ProgressTest, QuietPrintsNothingButErrors) {
  Reporter r(OutputMode::kQuiet, "controller");
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  r.Progress({"driving", 1, 2, ""});
  r.Note("a note");
  r.Event("status", {{"state", "idle"}});
  r.Summary({{"x", 1}}, 0);
  EXPECT_EQ(::testing::internal::GetCapturedStdout(), "");
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  ::testing::internal::CaptureStderr();
  r.Error("powerflex-controller", "it broke", 1);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "powerflex-controller: it broke\n");
}

TEST(ProgressTest, JsonErrorGoesToBothStreams) {
  Reporter r(OutputMode::kJson, "worker");
  ::testing::internal::CaptureStdout();
  ::testing::internal::CaptureStderr();
  r.Error("powerflex-worker", "bad \"id\"", 2);
  const std::string out = ::testing::internal::GetCapturedStdout();
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "powerflex-worker: bad \"id\"\n");
  const std::vector<nlohmann::json> lines = JsonLines(out);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0], nlohmann::json({{"event", "error"},
                                      {"role", "worker"},
                                      {"exit_code", 2},
                                      {"message", "bad \"id\""}}));
}

TEST(ProgressTest, PlainLinesAreWholeLines) {
  Reporter r(OutputMode::kPlain, "solve");
  ::testing::internal::CaptureStderr();
  r.Progress({"dp", 0, 4, ""});
  r.Progress({"dp", 4, 4, ""});
  r.Note("wrote x");
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(err.find('\r'), std::string::npos);  // no in-place rewriting off a terminal
  EXPECT_EQ(err.substr(0, 8), "dp: 0/4 ");
  EXPECT_NE(err.find("\ndp: 4/4 "), std::string::npos) << err;
  EXPECT_EQ(err.substr(err.size() - 8), "wrote x\n");
}

}  // namespace
}  // namespace powerflex::runtime
