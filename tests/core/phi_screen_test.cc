// The three-level screen of the default kernel and Decide (core/include/powerflex/core/
// phi_screen.h) against the double Mlp on every candidate: per group the same minimum, the
// same first argmin, and the exact value wherever the minimum can be, on groups made to be
// hard: exact ties (duplicated states), near-ties (states 1 ulp apart, fuel chosen so that
// costs agree to ~1e-12 g), the clamp's zero plateau, and large weights.
#include "powerflex/core/phi_screen.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/rng.h"

namespace powerflex::internal {
namespace {

struct Groups {
  std::vector<double> dx, dv, soc, fuel;
  std::vector<std::size_t> begin{0};
};

// A group of `size` candidates around a random centre; every third candidate is a copy or a
// 1-ulp neighbour of an earlier one, with fuel set so that its cost ties or nearly ties.
void AddGroup(const AdpModelSet& set, int k1, CounterRng* rng, int size, Groups* g) {
  const std::size_t first = g->dx.size();
  const double cx = rng->Uniform(-4.0, 4.0), cv = rng->Uniform(-1.5, 1.5),
               cs = rng->Uniform(0.5, 0.7);
  for (int j = 0; j < size; ++j) {
    const std::size_t c = g->dx.size();
    if (j >= 3 && j % 3 == 0) {
      const std::size_t src = first + static_cast<std::size_t>(rng->Uniform(0.0, j - 0.5));
      const bool ulp = j % 2 == 0;
      g->dx.push_back(ulp ? std::nextafter(g->dx[src], 1e9) : g->dx[src]);
      g->dv.push_back(g->dv[src]);
      g->soc.push_back(ulp ? std::nextafter(g->soc[src], -1e9) : g->soc[src]);
      // Fuel: equal, or so that the cost equals src's up to the value difference.
      Eigen::Matrix3Xd two(3, 2);
      two << g->dx[src], g->dx[c], g->dv[src], g->dv[c], g->soc[src], g->soc[c];
      Eigen::VectorXd v(2);
      set.Evaluate(k1, two, v);
      g->fuel.push_back(g->fuel[src] + (v(0) - v(1)));
    } else {
      g->dx.push_back(cx + rng->Uniform(-0.5, 0.5));
      g->dv.push_back(cv + rng->Uniform(-0.2, 0.2));
      g->soc.push_back(cs + rng->Uniform(-0.01, 0.01));
      g->fuel.push_back(rng->Uniform(0.0, 0.5));
    }
  }
  g->begin.push_back(g->dx.size());
}

void CheckAgainstEveryCandidate(const AdpModelSet& set, int k1, const Groups& g,
                                ScreenStats* stats) {
  const std::size_t m = g.dx.size();
  std::vector<double> value(m, std::numeric_limits<double>::quiet_NaN());
  ScreenCandidates c;
  c.dx = g.dx.data();
  c.dv = g.dv.data();
  c.soc = g.soc.data();
  c.fuel = g.fuel.data();
  c.group_begin = g.begin.data();
  c.groups = g.begin.size() - 1;
  ASSERT_TRUE(ScreenedPhiValues(set, k1, c, value.data(), stats));
  Eigen::Matrix3Xd X(3, static_cast<Eigen::Index>(m));
  for (std::size_t i = 0; i < m; ++i) X.col(static_cast<Eigen::Index>(i)) << g.dx[i], g.dv[i], g.soc[i];
  Eigen::VectorXd exact(static_cast<Eigen::Index>(m));
  set.Evaluate(k1, X, exact);
  for (std::size_t gi = 0; gi + 1 < g.begin.size(); ++gi) {
    double best_s = std::numeric_limits<double>::infinity(), best_e = best_s;
    std::size_t arg_s = m, arg_e = m;
    for (std::size_t i = g.begin[gi]; i < g.begin[gi + 1]; ++i) {
      ASSERT_FALSE(std::isnan(value[i])) << "candidate " << i << " not written";
      const double cs = g.fuel[i] + value[i];
      const double ce = g.fuel[i] + exact(static_cast<Eigen::Index>(i));
      if (cs < best_s) best_s = cs, arg_s = i;
      if (ce < best_e) best_e = ce, arg_e = i;
      // Every value is exact (a sure +0 of the clamp included) or +inf (checked below).
      const double e = exact(static_cast<Eigen::Index>(i));
      EXPECT_TRUE(value[i] == e || std::isinf(value[i]))
          << "candidate " << i << ": " << value[i] << " vs " << e;
    }
    EXPECT_EQ(arg_s, arg_e) << "group " << gi;
    EXPECT_EQ(best_s, best_e) << "group " << gi;
    // A dropped candidate's exact cost is above the minimum (it cannot tie it).
    for (std::size_t i = g.begin[gi]; i < g.begin[gi + 1]; ++i) {
      if (std::isinf(value[i])) {
        EXPECT_GT(g.fuel[i] + exact(static_cast<Eigen::Index>(i)), best_e) << "candidate " << i;
      }
    }
  }
}

TEST(PhiScreenTest, SameMinimumAndArgminAsEveryCandidateInDouble) {
  ScreenStats stats;
  int seed = 0;
  for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
    for (bool clamp : {true, false}) {
      for (double weight_scale : {1.0, 3.0}) {
        for (const std::vector<int>& hidden : {std::vector<int>{8, 8}, std::vector<int>{6}}) {
          AdpModelSet set(mode, 3, clamp);
          Mlp net(AdpModelSet::Inputs(mode), hidden);
          net.InitializeNguyenWidrow(static_cast<std::uint64_t>(500 + seed++));
          net.mutable_params() *= weight_scale;
          MlpNormalization norm = net.normalization();
          norm.input_offset = Eigen::VectorXd::Zero(net.inputs());
          norm.input_scale = Eigen::VectorXd::Constant(net.inputs(), 2.0);
          if (mode == Mode::kFixed) {
            norm.input_offset(0) = 0.6;
            norm.input_scale(0) = 0.05;
          }
          // Outputs around 0, so that the clamp's plateau is hit (clamp on).
          norm.output_offset = clamp ? 0.2 : 30.0;
          norm.output_scale = 5.0;
          net.set_normalization(norm);
          set.Set(1, net, FitSummary{});
          CounterRng rng(77, static_cast<std::uint64_t>(seed), 1);
          Groups g;
          for (int i = 0; i < 40; ++i) AddGroup(set, 1, &rng, 5 + (i * 37) % 120, &g);
          SCOPED_TRACE(testing::Message() << "mode " << ToString(mode) << " clamp " << clamp
                                          << " x" << weight_scale << " hidden "
                                          << hidden.size());
          CheckAgainstEveryCandidate(set, 1, g, &stats);
        }
      }
    }
  }
  // The screen did screen: the double network saw a fraction, the Mlp far fewer.
  EXPECT_LT(stats.double_screen, stats.candidates);
  EXPECT_LT(stats.exact, stats.double_screen);
}

// The per-thread copies of a network are keyed by address, parameters and normalisation: a
// model replaced in place with the same weights but another output offset (here from all
// values clamped to 0 to all positive) must not be screened with the old copy.
TEST(PhiScreenTest, ModelReplacedInPlaceIsCopiedAgain) {
  AdpModelSet set(Mode::kFlexible, 3, /*clamp_nonnegative=*/true);
  Mlp net(3, {8, 8});
  net.InitializeNguyenWidrow(9);
  MlpNormalization norm = net.normalization();
  norm.input_offset = Eigen::VectorXd::Zero(3);
  norm.input_scale = Eigen::VectorXd::Constant(3, 2.0);
  norm.output_scale = 1.0;
  CounterRng rng(5, 6, 7);
  Groups g;
  for (double offset : {-100.0, 100.0}) {
    norm.output_offset = offset;
    net.set_normalization(norm);
    set.Set(1, net, FitSummary{});
    if (g.dx.empty()) {
      for (int i = 0; i < 10; ++i) AddGroup(set, 1, &rng, 30, &g);
    }
    SCOPED_TRACE(testing::Message() << "output offset " << offset);
    CheckAgainstEveryCandidate(set, 1, g, nullptr);
  }
}

TEST(PhiScreenTest, DoesNotApplyToLogScaledSetsOrMissingNetworks) {
  AdpModelSet logged(Mode::kFixed, 3, true, 10.0);
  Mlp net(1, {4});
  net.InitializeNguyenWidrow(1);
  logged.Set(1, net, FitSummary{});
  const double soc = 0.6, zero = 0.0, fuel = 0.1;
  const std::size_t begin[2] = {0, 1};
  ScreenCandidates c;
  c.dx = &zero;
  c.dv = &zero;
  c.soc = &soc;
  c.fuel = &fuel;
  c.group_begin = begin;
  c.groups = 1;
  double value = -7.0;
  EXPECT_FALSE(ScreenedPhiValues(logged, 1, c, &value));
  AdpModelSet plain(Mode::kFixed, 3);
  EXPECT_FALSE(ScreenedPhiValues(plain, 1, c, &value));
  EXPECT_EQ(value, -7.0);
}

}  // namespace
}  // namespace powerflex::internal
