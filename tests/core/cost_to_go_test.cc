// The hook of cost_to_go.h: CostToGo::NetworkAt and EvaluateNetworkView. AdpModelSet's view is
// its Evaluate (bit for bit) and the formula of NetworkView; there is none where the set has no
// network (a missing step, the exact tail); and a cost-to-go of another type that returns a
// view gets the fast paths of Decide and the Bellman-target kernel (the screen runs, Evaluate
// sees a fraction of the candidates) with the reference's results, bit for bit.

#include "powerflex/core/cost_to_go.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/rng.h"
#include "test_util.h"

namespace powerflex {
namespace {

// A network phi_k with the state box as input normalisation and outputs of a few grams.
Mlp RandomNet(int inputs, std::uint64_t seed, double output_offset) {
  Mlp net(inputs, {8, 8});
  net.InitializeNguyenWidrow(seed);
  MlpNormalization norm;
  if (inputs == 3) {
    norm.input_offset = Eigen::Vector3d(0.0, 0.0, 0.6);
    norm.input_scale = Eigen::Vector3d(5.0, 2.0, 0.05);
  } else {
    norm.input_offset = Eigen::VectorXd::Constant(1, 0.6);
    norm.input_scale = Eigen::VectorXd::Constant(1, 0.05);
  }
  norm.output_offset = output_offset;
  norm.output_scale = 3.0;
  net.set_normalization(norm);
  return net;
}

Eigen::Matrix3Xd RandomStates(int n, std::uint64_t seed) {
  Eigen::Matrix3Xd X(3, n);
  for (int i = 0; i < n; ++i) {
    CounterRng rng(seed, 3, static_cast<std::uint64_t>(i));
    X.col(i) << rng.Uniform(-5.0, 5.0), rng.Uniform(-2.0, 2.0), rng.Uniform(0.55, 0.65);
  }
  return X;
}

TEST(NetworkViewTest, AdpModelSetViewIsItsEvaluateAndTheDocumentedFormula) {
  for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
    for (bool clamp : {true, false}) {
      for (double log_scale : {0.0, 10.0}) {
        SCOPED_TRACE(testing::Message()
                     << ToString(mode) << " clamp " << clamp << " log " << log_scale);
        AdpModelSet set(mode, 3, clamp, log_scale);
        const Mlp net = RandomNet(AdpModelSet::Inputs(mode), 11, log_scale > 0.0 ? 1.0 : 0.5);
        set.Set(1, net, FitSummary{});
        const NetworkView view = set.NetworkAt(1);
        ASSERT_TRUE(view);
        EXPECT_EQ(view.net, &set.net(1));
        EXPECT_EQ(view.soc_only, mode == Mode::kFixed);
        EXPECT_EQ(view.clamp_nonnegative, clamp);
        EXPECT_EQ(view.log_scale_g, log_scale);

        const Eigen::Matrix3Xd X = RandomStates(50, 4);
        Eigen::VectorXd by_set(X.cols()), by_view(X.cols());
        set.Evaluate(1, X, by_set);
        EvaluateNetworkView(view, X, by_view);
        EXPECT_TRUE(test::CompareMatrices(by_set, by_view, 0.0));  // the contract: same bits

        // The formula, one sample at a time (std::exp rather than Eigen's vectorised exp:
        // equal to rounding only).
        int negative = 0;
        for (Eigen::Index i = 0; i < X.cols(); ++i) {
          double y = mode == Mode::kFixed ? net.Evaluate(Eigen::VectorXd::Constant(1, X(2, i)))
                                          : net.Evaluate(Eigen::VectorXd(X.col(i)));
          if (log_scale > 0.0) y = log_scale * std::exp(std::min(y, 50.0)) - log_scale;
          negative += y < 0.0;
          if (clamp) y = std::max(y, 0.0);
          EXPECT_NEAR(by_view(i), y, 1e-12 * (1.0 + std::abs(y))) << "sample " << i;
        }
        if (log_scale == 0.0) {
          EXPECT_GT(negative, 0);  // the clamp was exercised
        }
      }
    }
  }
}

TEST(NetworkViewTest, NoneWithoutANetwork) {
  AdpModelSet set(Mode::kFlexible, 4);
  set.Set(0, RandomNet(3, 1, 0.0), FitSummary{});
  set.DeclareExactTail(2);  // phi_2, phi_3: DP values, never networks
  EXPECT_TRUE(set.NetworkAt(0));
  EXPECT_FALSE(set.NetworkAt(1));  // not trained
  EXPECT_FALSE(set.NetworkAt(2));
  EXPECT_FALSE(set.NetworkAt(3));
  EXPECT_FALSE(set.NetworkAt(-1));
  EXPECT_FALSE(set.NetworkAt(4));

  // The default of the interface.
  struct Zero final : CostToGo {
    void Evaluate(int, const Eigen::Ref<const Eigen::Matrix3Xd>&,
                  Eigen::Ref<Eigen::VectorXd> out) const override {
      out.setZero();
    }
  };
  EXPECT_FALSE(Zero().NetworkAt(0));
}

// Another type than AdpModelSet, with the same networks: what it evaluates is counted, and
// its view can be switched off.
class CountingNetworks final : public CostToGo {
 public:
  CountingNetworks(const AdpModelSet& set, bool with_view) : set_(set), with_view_(with_view) {}
  void Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override {
    evaluated_ += static_cast<long>(X.cols());
    EvaluateNetworkView(set_.NetworkAt(k), X, out);
  }
  NetworkView NetworkAt(int k) const override {
    return with_view_ ? set_.NetworkAt(k) : NetworkView{};
  }
  long evaluated() const { return evaluated_; }

 private:
  const AdpModelSet& set_;
  bool with_view_;
  mutable std::atomic<long> evaluated_{0};
};

struct Problem {
  ProblemConfig cfg;
  VehicleModel model;
  ReachableSets reach;
  AdpModelSet set;
  explicit Problem(Mode mode)
      : cfg(SmallConfig()),
        model(cfg, test::PriusEngine(), test::UddsWindow(190, 200)),
        reach(ReachableSets::Compute(model, mode, 2)),
        set(mode, model.steps(), true) {
    for (int k = 0; k < model.steps(); ++k) {
      set.Set(k, RandomNet(AdpModelSet::Inputs(mode), 100 + static_cast<std::uint64_t>(k), 2.0),
              FitSummary{});
    }
  }
  static ProblemConfig SmallConfig() {
    ProblemConfig c;
    c.reach.cell_dx_m = 0.1;
    c.reach.cell_dv_mps = 0.1;
    return c;
  }
};

TEST(NetworkViewTest, AnyCostToGoWithAViewTakesTheFastPaths) {
  for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
    SCOPED_TRACE(ToString(mode));
    const Problem p(mode);
    const int k = 3;
    const Eigen::Matrix3Xd X = DrawSamples(p.reach, k, 100, 9);
    ASSERT_EQ(X.cols(), 100);

    // The reference: every candidate through Evaluate, in double.
    const CountingNetworks plain(p.set, /*with_view=*/false);
    Eigen::VectorXd ref(X.cols());
    std::vector<Input> u_ref;
    std::vector<TargetStatus> s_ref;
    internal::ComputeBellmanTargetsReference(p.model, p.reach, mode, k, X, &plain, 2, ref, &u_ref,
                                             &s_ref);
    const long every = plain.evaluated();
    ASSERT_GT(every, 10 * X.cols());

    for (bool with_view : {true, false}) {
      SCOPED_TRACE(testing::Message() << "with view " << with_view);
      const CountingNetworks phi(p.set, with_view);
      ScreenStats stats;
      BellmanKernelOptions options;
      options.screen_stats = &stats;
      Eigen::VectorXd t(X.cols());
      std::vector<Input> u;
      std::vector<TargetStatus> s;
      ComputeBellmanTargetsWith(options, p.model, p.reach, mode, k, X, &phi, 2, t, &u, &s);
      EXPECT_TRUE(test::CompareMatrices(t, ref, 0.0));
      for (std::size_t i = 0; i < s.size(); ++i) {
        ASSERT_EQ(s[i], s_ref[i]);
        ASSERT_EQ(u[i].w_e_rad_s, u_ref[i].w_e_rad_s);
        ASSERT_EQ(u[i].dT_Nm, u_ref[i].dT_Nm);
      }
      if (with_view) {
        EXPECT_EQ(stats.candidates, every);  // the screen saw every candidate
        EXPECT_LT(phi.evaluated(), every / 4);
      } else {
        EXPECT_EQ(stats.candidates, 0);  // no screen: the kernel's reference path
        EXPECT_EQ(phi.evaluated(), every);
      }

      // Decide: the same decisions as the reference, through the screen with a view.
      CandidateSet sa, sb;
      const long before = phi.evaluated();
      long candidates = 0;
      for (Eigen::Index i = 0; i < X.cols(); ++i) {
        const State x{X(0, i), X(1, i), X(2, i)};
        const Decision a = Decide(p.model, p.reach, mode, k, x, &phi, &sa);
        const Decision b = internal::DecideReference(p.model, p.reach, mode, k, x, &plain, &sb);
        candidates += sb.size();
        ASSERT_EQ(a.found, b.found);
        if (!a.found) continue;
        ASSERT_EQ(a.u.w_e_rad_s, b.u.w_e_rad_s);
        ASSERT_EQ(a.u.dT_Nm, b.u.dT_Nm);
        ASSERT_EQ(a.cost, b.cost);
      }
      const long decided = phi.evaluated() - before;
      if (with_view) {
        EXPECT_LT(decided, candidates / 4);
      } else {
        EXPECT_EQ(decided, candidates);
      }
    }

    // The kernel's float path reads the network through the view: the same bits as for the
    // AdpModelSet itself.
    BellmanKernelOptions fast;
    fast.precision = KernelPrecision::kFloat;
    const CountingNetworks phi(p.set, true);
    Eigen::VectorXd a(X.cols()), b(X.cols());
    std::vector<Input> ua, ub;
    std::vector<TargetStatus> sa, sb;
    ComputeBellmanTargetsWith(fast, p.model, p.reach, mode, k, X, &phi, 2, a, &ua, &sa);
    ComputeBellmanTargetsWith(fast, p.model, p.reach, mode, k, X, &p.set, 2, b, &ub, &sb);
    EXPECT_TRUE(test::CompareMatrices(a, b, 0.0));
    EXPECT_EQ(phi.evaluated(), 0);
  }
}

}  // namespace
}  // namespace powerflex
