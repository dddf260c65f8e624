// The benchmark suite's pure parts on hand-made numbers: the terminal-set check, the
// aggregation over seeds, every quality-gate criterion just passing and just failing (with
// the "or G g" branches and the suite mean), the gate input read back from results.json,
// and the checks PrepareSuiteWindows makes before any run.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "powerflex/app/solve.h"
#include "powerflex/app/suite.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::app {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::StartsWith;

// A summary as summary.json has it (only the fields the suite reads).
nlohmann::json Summary(double fuel_comp_g, bool feasible = true, double soc = 0.6, double dx = 0.0,
                       double dv = 0.0) {
  return {{"fuel_comp_g", fuel_comp_g}, {"feasible", feasible},  {"terminal_soc", soc},
          {"terminal_dx_m", dx},        {"terminal_dv_mps", dv}, {"fuel_g", fuel_comp_g}};
}

TEST(SuiteTerminalTest, FeasibleAndInsideTheTerminalBox) {
  const ProblemBounds b;  // terminal dx [-2, 2], dv [-1.5, 1.5], soc [0.53, 0.67]
  EXPECT_TRUE(TerminalSetMet(Summary(1.0, true, 0.53, -2.0, 1.5), b));
  EXPECT_TRUE(TerminalSetMet(Summary(1.0, true, 0.67, 2.0, -1.5), b));
  EXPECT_FALSE(TerminalSetMet(Summary(1.0, false), b)) << "infeasible";
  EXPECT_FALSE(TerminalSetMet(Summary(1.0, true, 0.529), b)) << "SoC below the box";
  EXPECT_FALSE(TerminalSetMet(Summary(1.0, true, 0.6, 2.01), b)) << "dx outside";
  EXPECT_FALSE(TerminalSetMet(Summary(1.0, true, 0.6, 0.0, -1.51), b)) << "dv outside";
  nlohmann::json no_soc = Summary(1.0);
  no_soc.erase("terminal_soc");
  EXPECT_FALSE(TerminalSetMet(no_soc, b)) << "a summary without the field";
}

TEST(SuiteAggregateTest, MeanMinMaxSpread) {
  const ProblemBounds b;
  const FuelStats st = AggregateFuel({Summary(10.0), Summary(12.5), Summary(11.0)}, b);
  EXPECT_EQ(st.runs, 3);
  EXPECT_EQ(st.feasible, 3);
  EXPECT_TRUE(st.terminal_met_all);
  EXPECT_DOUBLE_EQ(st.mean_g, 33.5 / 3.0);
  EXPECT_EQ(st.min_g, 10.0);
  EXPECT_EQ(st.max_g, 12.5);
  EXPECT_EQ(st.spread_g, 2.5);
  EXPECT_DOUBLE_EQ(st.spread_percent, 100.0 * 2.5 / (33.5 / 3.0));
  EXPECT_LE(st.min_g, st.mean_g);
  EXPECT_LE(st.mean_g, st.max_g);
}

// Measured in the suite (NGSIM lane 1 leader, five equal seeds): the plain mean rounds one ulp
// below the values; the aggregate keeps min <= mean <= max and so equals them.
TEST(SuiteAggregateTest, MeanOfEqualRunsIsTheirValue) {
  const ProblemBounds b;
  const double v = 6.84428771745243;
  ASSERT_LT((v + v + v + v + v) / 5.0, v);  // the rounding this guards against
  const FuelStats st = AggregateFuel({Summary(v), Summary(v), Summary(v), Summary(v), Summary(v)}, b);
  EXPECT_EQ(st.mean_g, v);
  EXPECT_EQ(st.spread_g, 0.0);
}

TEST(SuiteAggregateTest, RunsOutsideTheTerminalSetAreCountedButNotAveraged) {
  const ProblemBounds b;
  // 0 g from an infeasible run and 1 g from one that ended at SoC 0.50 must not enter the mean.
  const FuelStats st =
      AggregateFuel({Summary(8.0), Summary(0.0, false), Summary(1.0, true, 0.50), Summary(9.0)}, b);
  EXPECT_EQ(st.runs, 4);
  EXPECT_EQ(st.feasible, 2);
  EXPECT_FALSE(st.terminal_met_all);
  EXPECT_EQ(st.mean_g, 8.5);
  EXPECT_EQ(st.min_g, 8.0);
  EXPECT_EQ(st.max_g, 9.0);
  EXPECT_EQ(st.spread_g, 1.0);
}

TEST(SuiteAggregateTest, SingleRunAndNoRun) {
  const ProblemBounds b;
  const FuelStats one = AggregateFuel({Summary(5.0)}, b);
  EXPECT_EQ(one.mean_g, 5.0);
  EXPECT_EQ(one.spread_g, 0.0);
  EXPECT_EQ(one.spread_percent, 0.0);
  const FuelStats none = AggregateFuel({Summary(5.0, false)}, b);
  EXPECT_EQ(none.feasible, 0);
  EXPECT_TRUE(std::isnan(none.mean_g));
  EXPECT_TRUE(std::isnan(none.spread_g));
  const FuelStats empty = AggregateFuel({}, b);
  EXPECT_EQ(empty.runs, 0);
  EXPECT_FALSE(empty.terminal_met_all);
}

// One window whose criteria all pass with room to spare; tests change one number.
GateWindowInput Window(const std::string& label = "W") {
  GateWindowInput w;
  w.label = label;
  w.seeds = {1, 2};
  w.has_adp = true;
  w.has_dp = true;
  w.adp_fixed_g = {50.0, 50.0};
  w.adp_flexible_g = {46.0, 46.0};
  w.dp_fixed_g = 50.0;
  w.dp_flexible_g = 46.0;
  w.runs = 7;
  w.runs_terminal_met = 7;
  return w;
}

const GateCheck& Find(const GateReport& r, const std::string& window,
                      const std::string& criterion) {
  for (const GateCheck& c : r.checks) {
    if (c.window == window && c.criterion == criterion) return c;
  }
  ADD_FAILURE() << "no check " << window << " / " << criterion;
  static const GateCheck kNone;
  return kNone;
}

// Passes/fails of one criterion of the single window W.
bool Passes(const GateWindowInput& w, const char* criterion) {
  const GateReport r = EvaluateGate({w});
  const GateCheck& c = Find(r, w.label, criterion);
  EXPECT_TRUE(c.evaluated) << criterion;
  return c.pass;
}

TEST(SuiteGateTest, AllPassOnAGoodWindow) {
  const GateReport r = EvaluateGate({Window("A"), Window("B")});
  EXPECT_EQ(r.evaluated, 2 * 6 + 1);
  EXPECT_EQ(r.passed, r.evaluated);
  EXPECT_TRUE(r.AllPass());
}

TEST(SuiteGateTest, FlexibleNotAboveFixed) {
  // fixed 100 g: tolerance max(0.5 % = 0.5 g, 0.05 g) = 0.5 g.
  GateWindowInput w = Window();
  w.adp_fixed_g = {100.0, 100.0};
  w.adp_flexible_g = {100.499, 99.0};
  w.dp_fixed_g = 100.0;
  w.dp_flexible_g = 100.0;
  EXPECT_TRUE(Passes(w, kGateFlexLeFixed));
  const GateCheck c = Find(EvaluateGate({w}), "W", kGateFlexLeFixed);
  EXPECT_NEAR(c.margin_g, 0.001, 1e-9);
  EXPECT_THAT(c.detail, HasSubstr("worst seed 1"));
  w.adp_flexible_g = {100.501, 99.0};
  EXPECT_FALSE(Passes(w, kGateFlexLeFixed));
  EXPECT_NEAR(Find(EvaluateGate({w}), "W", kGateFlexLeFixed).margin_g, -0.001, 1e-9);
}

TEST(SuiteGateTest, FlexibleNotAboveFixedGramBranch) {
  // fixed 4 g: 0.5 % is 0.02 g, so the tolerance is 0.05 g; 4.049 g is 1.2 % above fixed and
  // passes only through the "or 0.05 g" branch.
  GateWindowInput w = Window();
  w.adp_fixed_g = {4.0, 4.0};
  w.adp_flexible_g = {4.049, 3.9};
  EXPECT_TRUE(Passes(w, kGateFlexLeFixed));
  w.adp_flexible_g = {4.051, 3.9};
  EXPECT_FALSE(Passes(w, kGateFlexLeFixed));
}

TEST(SuiteGateTest, FlexibleNotAboveFixedPairsSeeds) {
  // The means are equal (105.1 vs 105 g + 0.525 g would pass), but seed 1's flexible run is
  // 10.2 g above seed 1's fixed run.
  GateWindowInput w = Window();
  w.adp_fixed_g = {100.0, 110.0};
  w.adp_flexible_g = {110.2, 100.0};
  EXPECT_FALSE(Passes(w, kGateFlexLeFixed));
  EXPECT_THAT(Find(EvaluateGate({w}), "W", kGateFlexLeFixed).detail, HasSubstr("seed 1"));
}

TEST(SuiteGateTest, FlexibleAdpNearDp) {
  // DP 50 g: tolerance max(3 % = 1.5 g, 0.1 g) = 1.5 g, on both sides.
  GateWindowInput w = Window();
  w.dp_flexible_g = 50.0;
  w.adp_fixed_g = {60.0, 60.0};
  w.dp_fixed_g = 60.0;
  for (double adp : {51.499, 48.501}) {
    w.adp_flexible_g = {50.0, adp};
    EXPECT_TRUE(Passes(w, kGateFlexAdpVsDp)) << adp;
  }
  for (double adp : {51.501, 48.499}) {
    w.adp_flexible_g = {50.0, adp};
    EXPECT_FALSE(Passes(w, kGateFlexAdpVsDp)) << adp;
    EXPECT_THAT(Find(EvaluateGate({w}), "W", kGateFlexAdpVsDp).detail, HasSubstr("worst seed 2"));
  }
}

TEST(SuiteGateTest, FlexibleAdpNearDpGramBranch) {
  // DP 2 g: 3 % is 0.06 g, so the tolerance is 0.1 g.
  GateWindowInput w = Window();
  w.dp_flexible_g = 2.0;
  w.adp_flexible_g = {2.099, 1.901};
  EXPECT_TRUE(Passes(w, kGateFlexAdpVsDp));
  w.adp_flexible_g = {2.101, 2.0};
  EXPECT_FALSE(Passes(w, kGateFlexAdpVsDp));
}

TEST(SuiteGateTest, FixedAdpNearDp) {
  // DP 50 g: tolerance 1 % = 0.5 g, no gram branch.
  GateWindowInput w = Window();
  w.dp_fixed_g = 50.0;
  w.adp_fixed_g = {50.499, 49.501};
  EXPECT_TRUE(Passes(w, kGateFixedAdpVsDp));
  w.adp_fixed_g = {50.0, 50.501};
  EXPECT_FALSE(Passes(w, kGateFixedAdpVsDp));
  w.adp_fixed_g = {49.499, 50.0};
  EXPECT_FALSE(Passes(w, kGateFixedAdpVsDp));
  // 2 g: 1 % is 0.02 g and stays the tolerance (0.03 g off fails).
  w.dp_fixed_g = 2.0;
  w.adp_fixed_g = {2.03, 2.0};
  EXPECT_FALSE(Passes(w, kGateFixedAdpVsDp));
}

TEST(SuiteGateTest, SeedSpread) {
  GateWindowInput w = Window();
  // Mean ~50 g: tolerance max(1 % of the mean, 0.05 g) ~ 0.5 g.
  w.adp_fixed_g = {49.75, 50.249};     // spread 0.499, mean 49.9995: tolerance 0.499995
  w.adp_flexible_g = {49.75, 50.251};  // spread 0.501, mean 50.0005: tolerance 0.500005
  w.dp_fixed_g = 50.0;
  w.dp_flexible_g = 50.0;
  EXPECT_TRUE(Passes(w, kGateSpreadFixed));
  EXPECT_FALSE(Passes(w, kGateSpreadFlexible));
  EXPECT_NEAR(Find(EvaluateGate({w}), "W", kGateSpreadFixed).margin_g, 0.000995, 1e-9);
  // Mean ~2 g: 1 % is 0.02 g, the tolerance 0.05 g.
  w.adp_fixed_g = {2.0, 2.049};
  w.adp_flexible_g = {2.0, 2.051};
  EXPECT_TRUE(Passes(w, kGateSpreadFixed));
  EXPECT_FALSE(Passes(w, kGateSpreadFlexible));
}

TEST(SuiteGateTest, SeedSpreadNeedsTwoSeeds) {
  GateWindowInput w = Window();
  w.seeds = {1};
  w.adp_fixed_g = {50.0};
  w.adp_flexible_g = {46.0};
  const GateReport r = EvaluateGate({w});
  EXPECT_FALSE(Find(r, "W", kGateSpreadFixed).evaluated);
  EXPECT_FALSE(Find(r, "W", kGateSpreadFlexible).evaluated);
  EXPECT_EQ(r.evaluated, 4 + 1);
  EXPECT_TRUE(r.AllPass());
}

TEST(SuiteGateTest, TerminalSetOnEveryRun) {
  GateWindowInput w = Window();
  EXPECT_TRUE(Passes(w, kGateTerminal));
  w.runs_terminal_met = 6;
  EXPECT_FALSE(Passes(w, kGateTerminal));
  EXPECT_EQ(Find(EvaluateGate({w}), "W", kGateTerminal).detail, "6 of 7 runs met the terminal set");
  w.runs = 0;
  w.runs_terminal_met = 0;
  EXPECT_FALSE(Passes(w, kGateTerminal)) << "a window without runs";
}

TEST(SuiteGateTest, MissingRunFailsEveryCriterionThatNeedsIt) {
  GateWindowInput w = Window();
  w.adp_flexible_g[1].reset();  // seed 2's flexible run did not meet the terminal set
  const GateReport r = EvaluateGate({w});
  for (const char* c : {kGateFlexLeFixed, kGateFlexAdpVsDp, kGateSpreadFlexible}) {
    EXPECT_FALSE(Find(r, "W", c).pass) << c;
    EXPECT_TRUE(std::isnan(Find(r, "W", c).margin_g)) << c;
    EXPECT_THAT(Find(r, "W", c).detail, HasSubstr("seed 2")) << c;
  }
  EXPECT_TRUE(Find(r, "W", kGateFixedAdpVsDp).pass);
  EXPECT_TRUE(Find(r, "W", kGateSpreadFixed).pass);
  EXPECT_FALSE(Find(r, "suite", kGateSuiteMean).pass);
  GateWindowInput no_dp = Window();
  no_dp.dp_fixed_g.reset();
  EXPECT_FALSE(Passes(no_dp, kGateFixedAdpVsDp));
}

TEST(SuiteGateTest, NotApplicableWithoutTheMethod) {
  GateWindowInput w = Window();
  w.has_dp = false;
  w.dp_fixed_g.reset();
  w.dp_flexible_g.reset();
  const GateReport r = EvaluateGate({w});
  EXPECT_FALSE(Find(r, "W", kGateFlexAdpVsDp).evaluated);
  EXPECT_FALSE(Find(r, "W", kGateFixedAdpVsDp).evaluated);
  EXPECT_FALSE(Find(r, "suite", kGateSuiteMean).evaluated);
  EXPECT_TRUE(Find(r, "W", kGateFlexLeFixed).evaluated);
  EXPECT_EQ(r.evaluated, 4);
}

TEST(SuiteGateTest, SuiteMean) {
  // Window means of flexible ADP 10 g and ~30.4 g against DP 10 g and 30 g: the suite means
  // are ~20.2 vs 20 g, tolerance 1 % = 0.2 g. The per-window criteria (3 %) pass throughout.
  GateWindowInput a = Window("A");
  a.adp_flexible_g = {10.0, 10.0};
  a.dp_flexible_g = 10.0;
  GateWindowInput b = Window("B");
  b.dp_flexible_g = 30.0;
  b.adp_flexible_g = {30.398, 30.4};  // mean 30.399: suite mean 20.1995, 0.0005 g inside
  b.adp_fixed_g = {31.0, 31.0};
  b.dp_fixed_g = 31.0;
  GateReport r = EvaluateGate({a, b});
  EXPECT_TRUE(Find(r, "suite", kGateSuiteMean).pass);
  EXPECT_NEAR(Find(r, "suite", kGateSuiteMean).margin_g, 0.0005, 1e-9);
  EXPECT_TRUE(Find(r, "B", kGateFlexAdpVsDp).pass);
  b.adp_flexible_g = {30.4, 30.402};  // mean 30.401: 0.0005 g outside
  r = EvaluateGate({a, b});
  EXPECT_FALSE(Find(r, "suite", kGateSuiteMean).pass);
  EXPECT_TRUE(Find(r, "B", kGateFlexAdpVsDp).pass) << "per window, 1.3 % is within 3 %";
  EXPECT_EQ(r.evaluated - r.passed, 1);
  // Below DP by as much fails too ("within").
  b.adp_flexible_g = {29.598, 29.6};
  EXPECT_FALSE(Find(EvaluateGate({a, b}), "suite", kGateSuiteMean).pass);
}

TEST(SuiteGateTest, TolerancesComeFromTheOptions) {
  GateWindowInput w = Window();
  w.adp_fixed_g = {100.0, 100.0};
  w.adp_flexible_g = {100.9, 99.0};
  w.dp_fixed_g = 100.0;
  w.dp_flexible_g = 100.0;
  EXPECT_FALSE(Find(EvaluateGate({w}), "W", kGateFlexLeFixed).pass);
  GateOptions o;
  o.flex_vs_fixed_percent = 1.0;
  EXPECT_TRUE(Find(EvaluateGate({w}, o), "W", kGateFlexLeFixed).pass);
}

TEST(SuiteGateTest, InputsFromResultsJson) {
  auto run = [](const char* method, const char* mode, nlohmann::json seed, double g, bool met) {
    return nlohmann::json{{"method", method},
                          {"mode", mode},
                          {"seed", seed},
                          {"terminal_met", met},
                          {"summary", Summary(g, met)}};
  };
  nlohmann::json results;
  results["suite"] = {{"seeds", nlohmann::json::array({3, 1})},
                      {"methods", nlohmann::json::array({"dp", "adp"})}};
  results["windows"] = nlohmann::json::array(
      {{{"label", "W"},
        {"runs",
         {run("dp", "fixed", nullptr, 20.0, true), run("dp", "flexible", nullptr, 18.0, true),
          run("adp", "fixed", 1, 20.1, true), run("adp", "flexible", 1, 18.2, false),
          run("adp", "fixed", 3, 20.3, true), run("adp", "flexible", 3, 18.4, true)}}}});
  const std::vector<GateWindowInput> in = GateInputsFromResults(results);
  ASSERT_EQ(in.size(), 1u);
  const GateWindowInput& w = in[0];
  EXPECT_EQ(w.seeds, (std::vector<std::uint64_t>{3, 1}));
  EXPECT_TRUE(w.has_adp);
  EXPECT_TRUE(w.has_dp);
  EXPECT_EQ(w.dp_fixed_g, 20.0);
  EXPECT_EQ(w.dp_flexible_g, 18.0);
  ASSERT_EQ(w.adp_fixed_g.size(), 2u);
  EXPECT_EQ(w.adp_fixed_g[0], 20.3) << "seed 3 first, as the suite lists it";
  EXPECT_EQ(w.adp_fixed_g[1], 20.1);
  EXPECT_EQ(w.adp_flexible_g[0], 18.4);
  EXPECT_FALSE(w.adp_flexible_g[1].has_value()) << "seed 1 did not meet the terminal set";
  EXPECT_EQ(w.runs, 6);
  EXPECT_EQ(w.runs_terminal_met, 5);
  const GateReport r = EvaluateGate(in);
  EXPECT_FALSE(Find(r, "W", kGateTerminal).pass);
  EXPECT_FALSE(Find(r, "W", kGateFlexLeFixed).pass);
}

SuiteOptions TinySuite(const std::string& windows) {
  SuiteOptions o;
  o.spec = io::ParseSuiteToml(
      "seeds = [1, 2, 3]\nquick_seeds = [2, 3]\nmethods = [\"dp\"]\n" + windows, "tiny.toml");
  o.data_dir = POWERFLEX_DATA_DIR;
  o.out_dir = test::MakeTempDir("suite-prepare");
  return o;
}

TEST(SuitePrepareTest, LoadsAndCutsTheSelectedWindows) {
  SuiteOptions o = TinySuite(
      "[[windows]]\nlabel = \"UDDS 190-250 s\"\nfile = \"cycle_udds.csv\"\nfrom_s = 190\n"
      "to_s = 250\n"
      "[[windows]]\nlabel = \"Lane 1, follower 2\"\nfile = \"ngsim_i80_platoon_lane1.csv\"\n"
      "vehicle = 2\nresample_dt_s = 1\nquick = true\n");
  std::vector<PreparedWindow> w = PrepareSuiteWindows(o);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0].slug, "udds-190-250-s");
  EXPECT_EQ(w[0].cycle.Steps(), 60);
  EXPECT_EQ(w[1].slug, "lane-1-follower-2");
  EXPECT_EQ(w[1].cycle.time_step_s, 1.0);
  EXPECT_EQ(SelectedSeeds(o), (std::vector<std::uint64_t>{1, 2, 3}));
  o.quick = true;
  w = PrepareSuiteWindows(o);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0].spec.label, "Lane 1, follower 2");
  EXPECT_EQ(SelectedSeeds(o), (std::vector<std::uint64_t>{2, 3}));
  o.seeds = 1;
  EXPECT_EQ(SelectedSeeds(o), (std::vector<std::uint64_t>{2}));
  o.seeds = 3;
  try {
    SelectedSeeds(o);
    ADD_FAILURE() << "--seeds 3 of 2 quick seeds";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("--seeds 3: must be in 1..2 (the quick_seeds of tiny.toml)"));
  }
}

std::string PrepareError(const SuiteOptions& o) {
  try {
    PrepareSuiteWindows(o);
  } catch (const io::LoadError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a LoadError";
  return "";
}

TEST(SuitePrepareTest, ProblemsNameTheFileWindowAndKey) {
  EXPECT_EQ(PrepareError(TinySuite("[[windows]]\nlabel = \"X\"\nfile = \"nope.csv\"\n")),
            "tiny.toml:4: windows[0] (X): file = \"nope.csv\": no such file in the data "
            "directory " POWERFLEX_DATA_DIR);
  EXPECT_THAT(PrepareError(TinySuite("[[windows]]\nlabel = \"X\"\nfile = \"cycle_udds.csv\"\n"
                                     "from_s = 1300\nto_s = 1400\n")),
              StartsWith("tiny.toml:4: windows[0] (X): DriveCycle::Segment"));
  EXPECT_THAT(
      PrepareError(TinySuite("[[windows]]\nlabel = \"X\"\nfile = \"ngsim_i80_platoon_lane1.csv\"\n"
                             "vehicle = 0\n")),
      AllOf(StartsWith("tiny.toml:4: windows[0] (X): the cycle's time step is 0.1"),
            HasSubstr("set resample_dt_s")));
  EXPECT_THAT(PrepareError(TinySuite("[[windows]]\nlabel = \"a b\"\nfile = \"cycle_udds.csv\"\n"
                                     "[[windows]]\nlabel = \"A-B\"\nfile = \"cycle_us06.csv\"\n")),
              StartsWith("tiny.toml:7: windows[1] (A-B): label: directory name \"a-b\" is also "
                         "that of tiny.toml:4: windows[0] (a b)"));
  SuiteOptions quick = TinySuite("[[windows]]\nlabel = \"X\"\nfile = \"cycle_udds.csv\"\n");
  quick.quick = true;
  EXPECT_EQ(PrepareError(quick), "tiny.toml: no window has quick = true (needed by --quick)");
}

// What --resume compares: ADP runs the whole config; DP and ECMS runs the config without
// [adp] (they read none of it), but every other section, kappa included.
TEST(MethodConfigDigestTest, DpAndEcmsIgnoreOnlyTheAdpSection) {
  ProblemConfig base;
  base.fuel_comp.kappa_g_per_unit_soc = 250.0;
  ProblemConfig adp_changed = base;
  adp_changed.adp.stall_rmse_tol_g = 0.01;
  adp_changed.adp.exact_tail_steps = 30;
  adp_changed.adp.seed = 7;
  ProblemConfig dp_changed = base;
  dp_changed.dp.rollout_candidates = 8;
  ProblemConfig kappa_changed = base;
  kappa_changed.fuel_comp.kappa_g_per_unit_soc = 251.0;
  EXPECT_EQ(MethodConfigDigest(base, Method::kAdp), io::ConfigDigest(base));
  EXPECT_NE(MethodConfigDigest(adp_changed, Method::kAdp), MethodConfigDigest(base, Method::kAdp));
  for (Method m : {Method::kDp, Method::kEcms}) {
    EXPECT_EQ(MethodConfigDigest(adp_changed, m), MethodConfigDigest(base, m)) << ToString(m);
    EXPECT_NE(MethodConfigDigest(dp_changed, m), MethodConfigDigest(base, m)) << ToString(m);
    EXPECT_NE(MethodConfigDigest(kappa_changed, m), MethodConfigDigest(base, m)) << ToString(m);
    EXPECT_NE(MethodConfigDigest(adp_changed, m), io::ConfigDigest(adp_changed))
        << "not the whole config";
  }
}

}  // namespace
}  // namespace powerflex::app
