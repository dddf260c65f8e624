// runtime::RunMain: each kind of failure gives its exit code and one report naming the
// program and the message; a body's own exit code passes through.
#include "powerflex/runtime/process.h"

#include <gtest/gtest.h>

#include <chrono>

#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "powerflex/io/errors.h"
#include "powerflex/runtime/cli.h"

namespace powerflex::runtime {
namespace {

struct Outcome {
  int rc = -1;
  std::string err;
  std::string out;
};

Outcome RunCaptured(OutputMode mode, const std::function<int()>& body) {
  Reporter reporter(mode, "worker");
  testing::internal::CaptureStderr();
  testing::internal::CaptureStdout();
  Outcome o;
  o.rc = RunMain("powerflex-worker", reporter, body);
  o.out = testing::internal::GetCapturedStdout();
  o.err = testing::internal::GetCapturedStderr();
  return o;
}

TEST(RunMainTest, TheExitHookGetsTheExitCodeOfEveryOutcome) {
  std::vector<int> seen;
  SetExitHook([&](int rc) { seen.push_back(rc); });
  EXPECT_EQ(RunCaptured(OutputMode::kPlain, [] { return kExitInfeasible; }).rc, kExitInfeasible);
  EXPECT_EQ(RunCaptured(OutputMode::kPlain, []() -> int { throw std::invalid_argument("x"); }).rc,
            kExitUsage);
  EXPECT_EQ(RunCaptured(OutputMode::kPlain, []() -> int { throw std::runtime_error("y"); }).rc,
            kExitFailure);
  SetExitHook({});  // none: RunMain only returns
  EXPECT_EQ(RunCaptured(OutputMode::kPlain, [] { return kExitOk; }).rc, kExitOk);
  EXPECT_EQ(seen, (std::vector<int>{kExitInfeasible, kExitUsage, kExitFailure}));
}

TEST(RunMainTest, TheBodysExitCodePassesThroughWithoutAReport) {
  const Outcome o = RunCaptured(OutputMode::kPlain, [] { return kExitInfeasible; });
  EXPECT_EQ(o.rc, 3);
  EXPECT_EQ(o.err, "");
  EXPECT_EQ(o.out, "");
}

TEST(RunMainTest, BadInputIsUsageAndOtherFailuresAreFailures) {
  const Outcome load = RunCaptured(OutputMode::kPlain, []() -> int {
    throw io::LoadError("configs/x.toml:3: adp.samples_per_step: -1, expected >= 1");
  });
  EXPECT_EQ(load.rc, 2);
  EXPECT_EQ(load.err,
            "powerflex-worker: configs/x.toml:3: adp.samples_per_step: -1, expected >= 1\n");
  const Outcome arg = RunCaptured(OutputMode::kPlain, []() -> int {
    throw std::invalid_argument("--threads 0: must be >= 1");
  });
  EXPECT_EQ(arg.rc, 2);
  EXPECT_EQ(arg.err, "powerflex-worker: --threads 0: must be >= 1\n");
  const Outcome run = RunCaptured(OutputMode::kPlain, []() -> int {
    throw std::runtime_error("job dir: cannot create");
  });
  EXPECT_EQ(run.rc, 1);
  EXPECT_EQ(run.err, "powerflex-worker: job dir: cannot create\n");
}

TEST(RunMainTest, JsonModeAlsoWritesTheErrorEvent) {
  const Outcome o =
      RunCaptured(OutputMode::kJson, []() -> int { throw std::runtime_error("lost the domain"); });
  EXPECT_EQ(o.rc, 1);
  EXPECT_EQ(o.err, "powerflex-worker: lost the domain\n");
  const nlohmann::json j = nlohmann::json::parse(o.out);
  EXPECT_EQ(j.at("event"), "error");
  EXPECT_EQ(j.at("role"), "worker");
  EXPECT_EQ(j.at("exit_code"), 1);
  EXPECT_EQ(j.at("message"), "lost the domain");
}

TEST(RunMainTest, PeakRssIsThisProcesssAndCoversWhatItHolds) {
  const long long before = PeakRssBytes();
  EXPECT_GT(before, 1 << 20);  // a gtest binary is more than a MiB resident
  std::string big(64 << 20, 'x');  // written, so 64 MiB are resident
  const long long after = PeakRssBytes();
  EXPECT_GE(after, before);       // a peak never falls
  EXPECT_GE(after, 64LL << 20);   // and covers the 64 MiB held now
  EXPECT_EQ(big[12345], 'x');
}

TEST(RunMainTest, CpuSecondsCountsWorkDoneAndNeverFalls) {
  const double before = CpuSeconds();
  EXPECT_GE(before, 0.0);
  // Busy for at least 50 ms of wall time on this thread: the CPU time grows by about that
  // (a lower bound only; the machine may be loaded, which stretches wall time, not CPU time).
  const auto t0 = std::chrono::steady_clock::now();
  volatile double sink = 0.0;
  double cpu = before;
  while ((cpu = CpuSeconds()) - before < 0.05) {
    for (int i = 0; i < 100000; ++i) sink = sink + 1e-9 * i;
    ASSERT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(60)) << "CPU time never grew";
  }
  EXPECT_GE(cpu, before + 0.05);
  EXPECT_GE(CpuSeconds(), cpu);
}

}  // namespace
}  // namespace powerflex::runtime
