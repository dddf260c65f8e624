// The fast Bellman-target kernel (bellman_kernel.h, mlp_float.h) against the reference:
// candidates bit-identical to GenerateCandidates, the double kernel bit-identical to Decide,
// the float kernel within a stated tolerance of the double brute force, and results
// independent of threads and chunking.

#include "powerflex/core/bellman_kernel.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iostream>
#include <limits>
#include <utility>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/mlp_float.h"
#include "powerflex/core/plant_tables.h"
#include "powerflex/core/rng.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

ProblemConfig SmallConfig(std::vector<int> hidden) {
  ProblemConfig cfg;
  cfg.adp.samples_per_step = 150;
  cfg.adp.hidden_layers = std::move(hidden);
  cfg.adp.max_iterations = 40;
  cfg.reach.cell_dx_m = 0.1;
  cfg.reach.cell_dv_mps = 0.1;
  return cfg;
}

// One trained model set per (mode, shape), shared by the tests below.
struct Trained {
  ProblemConfig cfg;
  VehicleModel model;
  ReachableSets reach;
  AdpModelSet set;
  Trained(std::vector<int> hidden, Mode mode)
      : cfg(SmallConfig(std::move(hidden))),
        model(cfg, PriusEngine(), UddsWindow(190, 200)),
        reach(ReachableSets::Compute(model, mode, 2)),
        set(TrainAdp(model, reach, mode, 2, nullptr)) {}
};

TEST(FastTanhTest, CloseToStdTanhEverywhere) {
  // Bound of mlp_float.h: truncation 1.2e-7 relative in exp, a few float roundings in the
  // reduction and the quotient; 5e-7 absolute leaves room for both.
  double worst = 0.0;
  for (int i = -400000; i <= 400000; ++i) {
    const float x = static_cast<float>(i) * 5e-5f;  // [-20, 20]
    worst = std::max(worst, std::abs(static_cast<double>(FastTanh(x)) - std::tanh(double{x})));
  }
  EXPECT_LT(worst, kFastTanhErrorFloat);
  EXPECT_EQ(FastTanh(0.0f), 0.0f);
  EXPECT_EQ(FastTanh(100.0f), 1.0f);
  EXPECT_EQ(FastTanh(-100.0f), -1.0f);
}

TEST(FastTanhTest, DoubleCloseToStdTanhEverywhere) {
  // Bound of mlp_float.h (kFastTanhErrorDouble = 1e-15): truncation 4e-18 relative in exp, a
  // few double roundings in the reduction, the polynomial and the quotient.
  double worst = 0.0;
  for (int i = -4000000; i <= 4000000; ++i) {
    const double x = static_cast<double>(i) * 1e-5;  // [-40, 40]
    worst = std::max(worst, std::abs(FastTanh(x) - std::tanh(x)));
  }
  for (int i = 1; i <= 200000; ++i) {  // near 0, where e - 1 cancels
    const double x = static_cast<double>(i) * 1e-9;
    worst = std::max(worst, std::abs(FastTanh(x) - std::tanh(x)));
    worst = std::max(worst, std::abs(FastTanh(-x) - std::tanh(-x)));
  }
  RecordProperty("worst", testing::PrintToString(worst));
  EXPECT_LT(worst, kFastTanhErrorDouble / 2) << "worst " << worst;
  EXPECT_EQ(FastTanh(0.0), 0.0);
  EXPECT_EQ(FastTanh(100.0), 1.0);
  EXPECT_EQ(FastTanh(-100.0), -1.0);
}

// The float network against the double Mlp on random inputs, for the specialised shapes
// (3-8-8-1, 1-8-8-1) and the generic path (3-6-1, 2-5-4-3-1). Float keeps 24 bits: with
// weights of size ~2 (Nguyen-Widrow) and <= 8 terms per sum, each layer adds < 1e-5 absolute
// error; 1e-4 in normalised output units is a safe bound.
TEST(FloatMlpTest, MatchesDoubleNetwork) {
  const std::vector<std::pair<int, std::vector<int>>> shapes = {
      {3, {8, 8}}, {1, {8, 8}}, {3, {6}}, {2, {5, 4, 3}}};
  for (const auto& [inputs, hidden] : shapes) {
    Mlp net(inputs, hidden);
    net.InitializeNguyenWidrow(42);
    const FloatMlp fnet(net);
    const long n = 64;
    Eigen::MatrixXd X(inputs, n);
    CounterRng rng(7, 1, 2);
    for (long c = 0; c < n; ++c) {
      for (int i = 0; i < inputs; ++i) X(i, c) = rng.Uniform(-1.0, 1.0);
    }
    std::vector<float> in(static_cast<std::size_t>(inputs * n));
    for (long c = 0; c < n; ++c) {
      for (int i = 0; i < inputs; ++i) in[static_cast<std::size_t>(i * n + c)] = static_cast<float>(X(i, c));
    }
    std::vector<float> out(static_cast<std::size_t>(n));
    fnet.EvaluateNormalized(in.data(), n, n, out.data());
    Eigen::VectorXd ref(n);
    MlpWorkspace ws;
    net.EvaluateNormalized(X, ref, &ws);
    for (long c = 0; c < n; ++c) {
      EXPECT_NEAR(out[static_cast<std::size_t>(c)], ref(c), 1e-4) << "inputs " << inputs << " sample " << c;
    }
  }
}

// The screens of the default kernel and of Decide rely on OutputErrorBound being a true bound
// on |float network - double network| for inputs within max_abs_input: checked directly on
// random networks with large weights, wide inputs and the specialised and generic shapes (the
// decision tests alone would miss a bound too small by less than their factor-4 margin). At
// initial-weight sizes it must also be useful: far below the size of the outputs.
template <typename T>
void CheckOutputErrorBound(double useful) {
  const std::vector<std::pair<int, std::vector<int>>> shapes = {
      {3, {8, 8}}, {1, {8, 8}}, {3, {6}}, {2, {5, 4, 3}}, {3, {16, 16}}};
  int net_seed = 0;
  for (const auto& [inputs, hidden] : shapes) {
    for (double weight_scale : {1.0, 4.0}) {
      for (double a : {0.5, 1.0, 3.0}) {
        Mlp net(inputs, hidden);
        net.InitializeNguyenWidrow(static_cast<std::uint64_t>(100 + net_seed++));
        net.mutable_params() *= weight_scale;
        const SimdMlp<T> fnet(net);
        const long n = 256;
        Eigen::MatrixXd X(inputs, n);
        CounterRng rng(11, static_cast<std::uint64_t>(net_seed), 3);
        for (long c = 0; c < n; ++c) {
          for (int i = 0; i < inputs; ++i) X(i, c) = rng.Uniform(-a, a);
        }
        double a0 = 0.0;
        std::vector<T> in(static_cast<std::size_t>(inputs * n));
        for (long c = 0; c < n; ++c) {
          for (int i = 0; i < inputs; ++i) {
            a0 = std::max(a0, std::abs(X(i, c)));
            in[static_cast<std::size_t>(i * n + c)] = static_cast<T>(X(i, c));
          }
        }
        std::vector<T> out(static_cast<std::size_t>(n));
        fnet.EvaluateNormalized(in.data(), n, n, out.data());
        Eigen::VectorXd ref(n);
        MlpWorkspace ws;
        net.EvaluateNormalized(X, ref, &ws);
        const double bound = fnet.OutputErrorBound(a0);
        double worst = 0.0, size = 0.0;
        for (long c = 0; c < n; ++c) {
          worst = std::max(worst, std::abs(static_cast<double>(out[static_cast<std::size_t>(c)]) - ref(c)));
          size = std::max(size, std::abs(ref(c)));
        }
        EXPECT_LE(worst, bound) << "shape " << inputs << "-" << hidden.size() << " hidden, x"
                                << weight_scale << ", |x| <= " << a;
        // Useful at Nguyen-Widrow sizes (trained networks' weights are of that order; with 4x
        // the weights the bound grows with the products of |W|, still sound, less sharp).
        if (weight_scale == 1.0) {
          EXPECT_LT(bound, useful * std::max(size, 1.0)) << "a vacuous bound screens nothing";
        }
      }
    }
  }
}
TEST(FloatMlpTest, OutputErrorBoundHolds) { CheckOutputErrorBound<float>(1e-3); }
// The same for the double SIMD network (the second screen): sound, and about 1e8 times sharper.
TEST(DoubleSimdMlpTest, OutputErrorBoundHolds) { CheckOutputErrorBound<double>(1e-11); }

// An ensemble's stored network (MergeEnsemble: block-diagonal hidden layers) evaluated with
// the zero columns of each row skipped gives the same bits as the sum over every column, in
// float and double, and the skip does cut the work (the blocks are found).
template <typename T>
void CheckZeroColumnsSkippedBitIdentically(int inputs, int K) {
  SCOPED_TRACE(testing::Message() << inputs << " inputs, " << K << " members");
  std::vector<Mlp> members;
  for (int m = 0; m < K; ++m) {
    Mlp net(inputs, {8, 8});
    net.InitializeNguyenWidrow(static_cast<std::uint64_t>(40 + m));
    members.push_back(net);
  }
  const Mlp stored = internal::MergeEnsemble(members);
  ASSERT_EQ(stored.hidden(), (std::vector<int>{8 * K, 8 * K}));
  // The skipping network takes the ensemble's member-by-member path; the dense one the
  // generic path over every column.
  const SimdMlp<T> skipping(stored);
  const SimdMlp<T> dense(stored, /*skip_zero_columns=*/false);
  // Layers I -> 8K, 8K -> 8K in K 8 x 8 blocks, 8K -> 1.
  const int H = 8 * K;
  EXPECT_EQ(dense.MatmulFlopsPerCandidate(), 2.0 * (inputs * H + H * H + H));
  EXPECT_EQ(skipping.MatmulFlopsPerCandidate(), 2.0 * (inputs * H + K * 8 * 8 + H));
  const long n = 512;
  std::vector<T> in(static_cast<std::size_t>(inputs * n));
  CounterRng rng(5, 6, 7);
  for (T& v : in) v = static_cast<T>(rng.Uniform(-1.2, 1.2));
  std::vector<T> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
  skipping.EvaluateNormalized(in.data(), n, n, a.data());
  dense.EvaluateNormalized(in.data(), n, n, b.data());
  for (long c = 0; c < n; ++c) {
    ASSERT_EQ(std::memcmp(&a[static_cast<std::size_t>(c)], &b[static_cast<std::size_t>(c)],
                          sizeof(T)), 0)
        << "candidate " << c << ": " << a[static_cast<std::size_t>(c)] << " vs "
        << b[static_cast<std::size_t>(c)];
  }
  // The members' own mean, in double: the stored network is their mean.
  MlpWorkspace ws;
  Eigen::MatrixXd X(inputs, 1);
  Eigen::VectorXd y(1);
  double mean = 0.0;
  for (int i = 0; i < inputs; ++i) {
    X(i, 0) = static_cast<double>(in[static_cast<std::size_t>(i * n)]);
  }
  for (const Mlp& m : members) {
    m.EvaluateNormalized(X, y, &ws);
    mean += y(0) / K;
  }
  EXPECT_NEAR(static_cast<double>(a[0]), mean, sizeof(T) == 4 ? 1e-4 : 1e-12);
}
TEST(FloatMlpTest, EnsembleZeroColumnsSkippedBitIdentically) {
  for (int inputs : {1, 3}) {
    for (int K : {2, 5}) CheckZeroColumnsSkippedBitIdentically<float>(inputs, K);
  }
}
TEST(DoubleSimdMlpTest, EnsembleZeroColumnsSkippedBitIdentically) {
  for (int inputs : {1, 3}) {
    for (int K : {2, 5}) CheckZeroColumnsSkippedBitIdentically<double>(inputs, K);
  }
}

// The AVX-512 path runs the AVX2 path's lane-wise source on 64-byte vectors: the same bits,
// in float and double, for the specialised and the generic shapes and an ensemble (where the
// CPU has both; otherwise the paths taken are compared, and the test says so). The baseline
// (no FMA) is within the error bound of both.
template <typename T>
void CheckVectorPathsAgree() {
  using internal::VectorIsa;
  const std::vector<std::pair<int, std::vector<int>>> shapes = {
      {3, {8, 8}}, {1, {8, 8}}, {3, {6}}, {2, {5, 4, 3}}, {3, {40, 40}}};
  for (const auto& [inputs, hidden] : shapes) {
    Mlp net(inputs, hidden);
    net.InitializeNguyenWidrow(77);
    const SimdMlp<T> wide(net, true, VectorIsa::kAvx512);
    const SimdMlp<T> narrow(net, true, VectorIsa::kAvx2);
    const SimdMlp<T> base(net, true, VectorIsa::kBaseline);
    if (hidden.size() == 2 && hidden[0] == 8 && inputs == 3) {
      std::cout << "paths: " << wide.Isa() << " / " << narrow.Isa() << " / " << base.Isa() << "\n";
    }
    const long n = 4 * SimdMlp<T>::kLanes;
    std::vector<T> in(static_cast<std::size_t>(inputs * n));
    CounterRng rng(9, 8, 7);
    for (T& v : in) v = static_cast<T>(rng.Uniform(-1.5, 1.5));
    std::vector<T> a(static_cast<std::size_t>(n)), b(a), c(a);
    wide.EvaluateNormalized(in.data(), n, n, a.data());
    narrow.EvaluateNormalized(in.data(), n, n, b.data());
    base.EvaluateNormalized(in.data(), n, n, c.data());
    const double bound = 2.0 * wide.OutputErrorBound(1.5);
    for (long k = 0; k < n; ++k) {
      const std::size_t i = static_cast<std::size_t>(k);
      ASSERT_EQ(std::memcmp(&a[i], &b[i], sizeof(T)), 0)
          << wide.Isa() << " vs " << narrow.Isa() << ", candidate " << k << ": " << a[i]
          << " vs " << b[i];
      EXPECT_LE(std::abs(static_cast<double>(a[i]) - static_cast<double>(c[i])), bound);
    }
  }
}
TEST(FloatMlpTest, Avx512AndAvx2PathsGiveTheSameBits) { CheckVectorPathsAgree<float>(); }
TEST(DoubleSimdMlpTest, Avx512AndAvx2PathsGiveTheSameBits) { CheckVectorPathsAgree<double>(); }

// The hoisted plant of AppendCandidates performs the same operations as Powertrain /
// SocDeltaAndFuel, so candidates, fuel and next states are equal to the last bit.
TEST(BellmanKernelTest, CandidatesBitIdenticalToGenerateCandidates) {
  for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
    const ProblemConfig cfg = SmallConfig({8, 8});
    const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 200));
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    int total = 0;
    for (int k : {0, 3, model.steps() - 1}) {
      const internal::PlantTables tables = internal::MakePlantTables(model, mode, k);
      const Eigen::Matrix3Xd X = DrawSamples(reach, k, 60, 99);
      CandidateSet ref;
      for (Eigen::Index i = 0; i < X.cols(); ++i) {
        const State x{X(0, i), X(1, i), X(2, i)};
        GenerateCandidates(model, reach, mode, k, x, &ref);
        std::vector<int> idx;
        std::vector<double> fuel, dx, dv, soc;
        internal::AppendCandidates(model, reach, mode, k, tables, x, &idx, &fuel, &dx, &dv, &soc);
        ASSERT_EQ(static_cast<int>(idx.size()), ref.size()) << "k " << k << " sample " << i;
        const std::size_t nw = tables.w_e.size();
        for (int c = 0; c < ref.size(); ++c) {
          const std::size_t u = static_cast<std::size_t>(c);
          const std::size_t id = static_cast<std::size_t>(idx[u]);
          EXPECT_EQ(tables.w_e[id % nw], ref.inputs[u].w_e_rad_s);
          EXPECT_EQ(tables.dT[id / nw], ref.inputs[u].dT_Nm);
          EXPECT_EQ(fuel[u], ref.fuel_g[u]);
          EXPECT_EQ(dx[u], ref.next(0, c));
          EXPECT_EQ(dv[u], ref.next(1, c));
          EXPECT_EQ(soc[u], ref.next(2, c));
        }
        total += ref.size();
      }
    }
    EXPECT_GT(total, 1000) << ToString(mode);  // the comparison is not vacuous
  }
}

// kDouble (the double network on every candidate) and the default kDoubleScreened (the
// three-level screen of phi_screen.h): the same targets and argmins as the reference
// (DecideReference per sample), bit for bit.
TEST(BellmanKernelTest, DoubleKernelBitIdenticalToReference) {
  for (KernelPrecision precision : {KernelPrecision::kDouble, KernelPrecision::kDoubleScreened})
  for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
    const Trained t({8, 8}, mode);
    for (int k : {0, 4, t.model.steps() - 2, t.model.steps() - 1}) {
      const Eigen::Matrix3Xd X = DrawSamples(t.reach, k, 200, 5);
      const CostToGo* phi = k + 1 < t.model.steps() ? &t.set : nullptr;
      Eigen::VectorXd a(X.cols()), b(X.cols());
      std::vector<Input> ua, ub;
      std::vector<TargetStatus> sa, sb;
      BellmanKernelOptions exact;
      exact.precision = precision;
      ComputeBellmanTargetsWith(exact, t.model, t.reach, mode, k, X, phi, 2, a, &ua, &sa);
      internal::ComputeBellmanTargetsReference(t.model, t.reach, mode, k, X, phi, 2, b, &ub, &sb);
      for (Eigen::Index i = 0; i < X.cols(); ++i) {
        const std::size_t s = static_cast<std::size_t>(i);
        ASSERT_EQ(sa[s], sb[s]);
        if (sa[s] != TargetStatus::kOk) continue;
        EXPECT_EQ(a(i), b(i)) << "k " << k << " sample " << i;
        EXPECT_EQ(ua[s].w_e_rad_s, ub[s].w_e_rad_s);
        EXPECT_EQ(ua[s].dT_Nm, ub[s].dT_Nm);
      }
    }
  }
}

// Decide screens the candidates (phi_screen.h: float, then double SIMD network) and evaluates
// only what can still be the argmin with the double Mlp: the decisions (input, cost, next state, fuel) must be those of the reference, which
// evaluates every candidate in double, bit for bit. Several network shapes, both modes, the
// last steps (psi next) and states on the zero-cost plateau (many exact ties) included.
TEST(DecideTest, ScreenedDecisionsIdenticalToReference) {
  for (const auto& hidden : std::vector<std::vector<int>>{{8, 8}, {6}, {5, 7}}) {
    for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
      const Trained t(hidden, mode);
      CandidateSet sa, sb;
      int decisions = 0;
      for (int k = 0; k < t.model.steps(); ++k) {
        const Eigen::Matrix3Xd X = DrawSamples(t.reach, k, 150, 77);
        const CostToGo* phi = k + 1 < t.model.steps() ? &t.set : nullptr;
        for (Eigen::Index i = 0; i < X.cols(); ++i) {
          const State x{X(0, i), X(1, i), X(2, i)};
          const Decision a = Decide(t.model, t.reach, mode, k, x, phi, &sa);
          const Decision b = internal::DecideReference(t.model, t.reach, mode, k, x, phi, &sb);
          ASSERT_EQ(a.found, b.found) << "k " << k << " sample " << i;
          if (!a.found) continue;
          ++decisions;
          ASSERT_EQ(a.u.w_e_rad_s, b.u.w_e_rad_s) << "k " << k << " sample " << i;
          ASSERT_EQ(a.u.dT_Nm, b.u.dT_Nm) << "k " << k << " sample " << i;
          ASSERT_EQ(a.cost, b.cost) << "k " << k << " sample " << i;
          ASSERT_EQ(a.fuel_g, b.fuel_g);
          ASSERT_EQ(a.next.dx_m, b.next.dx_m);
          ASSERT_EQ(a.next.dv_mps, b.next.dv_mps);
          ASSERT_EQ(a.next.soc, b.next.soc);
        }
      }
      EXPECT_GT(decisions, 1000);
    }
  }
}

// The rollout of Algorithm 2 with the screened Decide is the reference rollout.
TEST(DecideTest, RolloutIdenticalToReference) {
  const Trained t({8, 8}, Mode::kFlexible);
  const State x0 = InitialState(t.cfg, Mode::kFlexible);
  const RolloutResult r = RunClosedLoop(t.model, t.reach, Mode::kFlexible, x0, t.set);
  ASSERT_TRUE(r.feasible) << r.reason;
  CandidateSet scratch;
  State x = x0;
  for (int k = 0; k < t.model.steps(); ++k) {
    const Decision d =
        internal::DecideReference(t.model, t.reach, Mode::kFlexible, k, x, &t.set, &scratch);
    ASSERT_TRUE(d.found);
    EXPECT_EQ(r.trajectory[static_cast<std::size_t>(k)].u.w_e_rad_s, d.u.w_e_rad_s) << k;
    EXPECT_EQ(r.trajectory[static_cast<std::size_t>(k)].u.dT_Nm, d.u.dT_Nm) << k;
    x = t.model.Step(k, x, d.u).next;
  }
  EXPECT_EQ(r.terminal.soc, x.soc);
}

// The float kernel against the double reference. Tolerance: the network output differs by at
// most 1e-4 normalised units (FloatMlpTest; inputs are rounded to float, 6e-8 relative, which
// moves the output by |grad| * 6e-8, far less), i.e. 1e-4 * output_scale grams, plus the
// relative rounding of the sum fuel + phi. The argmin may differ only where two candidates
// are within that tolerance of each other: then the reference cost of the float argmin must
// be within 2 tol of the reference minimum.
TEST(BellmanKernelTest, FloatKernelWithinToleranceOfDouble) {
  for (const auto& hidden : std::vector<std::vector<int>>{{8, 8}, {6}}) {
    for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
      const Trained t(hidden, mode);
      int compared = 0;
      int same_argmin = 0;
      for (int k : {0, 4, t.model.steps() - 2}) {
        const Eigen::Matrix3Xd X = DrawSamples(t.reach, k, 200, 11);
        Eigen::VectorXd f(X.cols()), d(X.cols());
        std::vector<Input> uf, ud;
        std::vector<TargetStatus> sf, sd;
        BellmanKernelOptions fast;
        fast.precision = KernelPrecision::kFloat;
        ComputeBellmanTargetsWith(fast, t.model, t.reach, mode, k, X, &t.set, 2, f, &uf, &sf);
        internal::ComputeBellmanTargetsReference(t.model, t.reach, mode, k, X, &t.set, 2, d, &ud,
                                                 &sd);
        const double tol = 1e-4 * std::abs(t.set.net(k + 1).normalization().output_scale);
        for (Eigen::Index i = 0; i < X.cols(); ++i) {
          const std::size_t s = static_cast<std::size_t>(i);
          ASSERT_EQ(sf[s], sd[s]);
          if (sf[s] != TargetStatus::kOk) continue;
          ++compared;
          EXPECT_NEAR(f(i), d(i), tol + 1e-12 * std::abs(d(i))) << "k " << k << " sample " << i;
          if (uf[s].w_e_rad_s == ud[s].w_e_rad_s && uf[s].dT_Nm == ud[s].dT_Nm) {
            ++same_argmin;
            continue;
          }
          // Reference cost of the float argmin.
          const State x{X(0, i), X(1, i), X(2, i)};
          const StepResult r = t.model.Step(k, x, uf[s]);
          ASSERT_TRUE(r.feasible() && t.reach.Contains(k + 1, r.next));
          Eigen::Matrix3Xd one(3, 1);
          one << r.next.dx_m, r.next.dv_mps, r.next.soc;
          Eigen::VectorXd v(1);
          t.set.Evaluate(k + 1, one, v);
          EXPECT_LE(r.fuel_g + v(0), d(i) + 2.0 * tol) << "k " << k << " sample " << i;
        }
      }
      EXPECT_GT(compared, 300);
      EXPECT_GT(same_argmin, compared * 9 / 10);  // near-ties are the exception
    }
  }
}

// Targets are a pure function of the states: the same bits for 1 and 2 threads and for any
// chunk size (a candidate's lane and block never change its value).
TEST(BellmanKernelTest, IndependentOfThreadsAndChunking) {
  const Trained t({8, 8}, Mode::kFlexible);
  const int k = 3;
  const Eigen::Matrix3Xd X = DrawSamples(t.reach, k, 300, 21);
  Eigen::VectorXd ref(X.cols());
  std::vector<Input> uref;
  std::vector<TargetStatus> sref;
  for (KernelPrecision p : {KernelPrecision::kFloat, KernelPrecision::kDouble,
                            KernelPrecision::kDoubleScreened}) {
  BellmanKernelOptions first;
  first.precision = p;
  ComputeBellmanTargetsWith(first, t.model, t.reach, Mode::kFlexible, k, X, &t.set, 1, ref, &uref,
                            &sref);
  for (int threads : {1, 2}) {
    for (int chunk : {1, 3, 4, 17}) {
      BellmanKernelOptions o;
      o.precision = p;
      o.chunk_samples = chunk;
      Eigen::VectorXd got(X.cols());
      std::vector<Input> u;
      std::vector<TargetStatus> s;
      ComputeBellmanTargetsWith(o, t.model, t.reach, Mode::kFlexible, k, X, &t.set, threads, got,
                                &u, &s);
      EXPECT_TRUE(test::CompareMatrices(got, ref, 0.0)) << threads << " threads, chunk " << chunk;
      for (std::size_t i = 0; i < s.size(); ++i) {
        EXPECT_EQ(u[i].w_e_rad_s, uref[i].w_e_rad_s);
        EXPECT_EQ(u[i].dT_Nm, uref[i].dT_Nm);
      }
    }
  }
  // A state evaluated alone gets the same target as inside the batch.
  Eigen::VectorXd one(1);
  std::vector<Input> u1;
  std::vector<TargetStatus> s1;
  ComputeBellmanTargetsWith(first, t.model, t.reach, Mode::kFlexible, k, X.col(7), &t.set, 1, one,
                            &u1, &s1);
  EXPECT_EQ(one(0), ref(7));
  }
}

}  // namespace
}  // namespace powerflex
