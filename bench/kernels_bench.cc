// Kernel benchmarks of docs/performance.md (run them all with bench/run.sh).
//
// The fixture: the default config (configs/paper.toml = ProblemConfig defaults), UDDS
// 190-198 s, flexible demand, phi_0..phi_7 trained by Algorithm 1; the kernels compute the
// Bellman targets of step kStep against phi_{kStep+1}. "cand/s" counts grid candidates
// (46 x 31 = 1426 per sample, admissible or not), the same for every variant.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <memory>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/gram.h"
#include "powerflex/core/mlp_float.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"

namespace powerflex::bench {

double GemmAvx2(int n, int reps);

namespace {

constexpr int kStep = 2;

EngineMapData Prius() {
  const std::string d = POWERFLEX_DATA_DIR;
  return io::LoadEngineMapData(d + "/fc_prius_jpn_fuel_map.csv", d + "/fc_prius_jpn_max_torque.csv");
}

struct Fixture {
  ProblemConfig cfg;
  std::unique_ptr<VehicleModel> model;
  std::unique_ptr<ReachableSets> reach;
  AdpModelSet set;
  Eigen::Matrix3Xd X;  // 1000 samples of step kStep
  double grid = 0.0;   // candidates per sample
};

const Fixture& F() {
  static const Fixture* f = [] {
    auto* x = new Fixture;
    const DriveCycle cycle =
        io::LoadDriveCycleCsv(std::string(POWERFLEX_DATA_DIR) + "/cycle_udds.csv").Segment(190, 198);
    x->model = std::make_unique<VehicleModel>(x->cfg, Prius(), cycle);
    x->reach = std::make_unique<ReachableSets>(ReachableSets::Compute(*x->model, Mode::kFlexible, 2));
    x->set = TrainAdp(*x->model, *x->reach, Mode::kFlexible, 2, nullptr);
    x->X = DrawSamples(*x->reach, kStep, x->cfg.adp.samples_per_step, x->cfg.adp.seed);
    x->grid = static_cast<double>(x->model->engine_speed_grid().size() *
                                  x->model->torque_deviation_grid().size());
    return x;
  }();
  return *f;
}

void SetCandidateRate(benchmark::State& st, double samples) {
  st.counters["cand_per_s"] =
      benchmark::Counter(samples * F().grid, benchmark::Counter::kIsIterationInvariantRate);
}

// (a) The straightforward scalar evaluation: for every grid input the plant step, membership
// of X' in R(k+1), phi_{k+1} of that one state (double), as the brute-force test does.
void BM_KernelScalar(benchmark::State& st) {
  const Fixture& f = F();
  const int samples = 20;
  Eigen::Matrix3Xd one(3, 1);
  Eigen::VectorXd out(1);
  for (auto _ : st) {
    double sum = 0.0;
    for (int i = 0; i < samples; ++i) {
      const State x{f.X(0, i), f.X(1, i), f.X(2, i)};
      double best = INFINITY;
      for (double dT : f.model->torque_deviation_grid()) {
        for (double w : f.model->engine_speed_grid()) {
          const StepResult r = f.model->Step(kStep, x, Input{w, dT});
          if (!r.feasible() || !f.reach->Contains(kStep + 1, r.next)) continue;
          one << r.next.dx_m, r.next.dv_mps, r.next.soc;
          f.set.Evaluate(kStep + 1, one, out);
          best = std::min(best, r.fuel_g + out(0));
        }
      }
      sum += best;
    }
    benchmark::DoNotOptimize(sum);
  }
  SetCandidateRate(st, samples);
}
BENCHMARK(BM_KernelScalar)->Unit(benchmark::kMillisecond);

// The previous kernel: Decide per sample (double network, one batch per sample).
void BM_KernelReference(benchmark::State& st) {
  const Fixture& f = F();
  Eigen::VectorXd t(f.X.cols());
  std::vector<Input> u;
  std::vector<TargetStatus> s;
  for (auto _ : st) {
    internal::ComputeBellmanTargetsReference(*f.model, *f.reach, Mode::kFlexible, kStep, f.X,
                                             &f.set, 1, t, &u, &s);
    benchmark::DoNotOptimize(t.data());
  }
  SetCandidateRate(st, static_cast<double>(f.X.cols()));
}
BENCHMARK(BM_KernelReference)->Unit(benchmark::kMillisecond);

void RunKernel(benchmark::State& st, KernelPrecision p, int threads) {
  const Fixture& f = F();
  BellmanKernelOptions o;
  o.precision = p;
  Eigen::VectorXd t(f.X.cols());
  std::vector<Input> u;
  std::vector<TargetStatus> s;
  for (auto _ : st) {
    ComputeBellmanTargetsWith(o, *f.model, *f.reach, Mode::kFlexible, kStep, f.X, &f.set,
                              threads, t, &u, &s);
    benchmark::DoNotOptimize(t.data());
  }
  SetCandidateRate(st, static_cast<double>(f.X.cols()));
  if (p == KernelPrecision::kDoubleScreened) {
    // The share of the candidates each level of the screen evaluates (phi_screen.h), once.
    ScreenStats stats;
    o.screen_stats = &stats;
    ComputeBellmanTargetsWith(o, *f.model, *f.reach, Mode::kFlexible, kStep, f.X, &f.set, 1, t,
                              &u, &s);
    o.screen_stats = nullptr;
    const double all = static_cast<double>(std::max(1L, stats.candidates));
    st.counters["double_screen_share"] = static_cast<double>(stats.double_screen) / all;
    st.counters["exact_share"] = static_cast<double>(stats.exact) / all;
  }
  // Max |target - double target| (float: its error; screened: 0 expected), once.
  if (p != KernelPrecision::kDouble) {
    Eigen::VectorXd d(f.X.cols());
    o.precision = KernelPrecision::kDouble;
    ComputeBellmanTargetsWith(o, *f.model, *f.reach, Mode::kFlexible, kStep, f.X, &f.set, 1, d,
                              &u, &s);
    double worst = 0.0;
    for (Eigen::Index i = 0; i < d.size(); ++i) {
      if (std::isfinite(d(i))) worst = std::max(worst, std::abs(t(i) - d(i)));
    }
    st.counters["max_err_g"] = worst;
  }
}
void BM_KernelFloat(benchmark::State& st) { RunKernel(st, KernelPrecision::kFloat, 1); }
void BM_KernelDouble(benchmark::State& st) { RunKernel(st, KernelPrecision::kDouble, 1); }
void BM_KernelScreened(benchmark::State& st) {
  RunKernel(st, KernelPrecision::kDoubleScreened, 1);
}
BENCHMARK(BM_KernelScreened)->Unit(benchmark::kMillisecond);
void BM_KernelFloat2Threads(benchmark::State& st) { RunKernel(st, KernelPrecision::kFloat, 2); }
BENCHMARK(BM_KernelFloat)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_KernelDouble)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_KernelFloat2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();

// A network alone on 16384 candidates: full (with tanh) or the layer products only.
void RunNetOn(benchmark::State& st, const FloatMlp& net, bool matmul_only) {
  const long n = 16384;
  std::vector<float> in(static_cast<std::size_t>(3 * n)), out(static_cast<std::size_t>(n));
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = std::sin(0.37f * static_cast<float>(i));
  for (auto _ : st) {
    if (matmul_only) {
      net.MatmulOnly(in.data(), n, n, out.data());
    } else {
      net.EvaluateNormalized(in.data(), n, n, out.data());
    }
    benchmark::DoNotOptimize(out.data());
  }
  st.counters["cand_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  st.counters["flops"] = benchmark::Counter(static_cast<double>(n) * net.MatmulFlopsPerCandidate(),
                                            benchmark::Counter::kIsIterationInvariantRate);
  st.SetLabel(net.Isa());
}
// The fixture's phi_{k+1}.
void RunNet(benchmark::State& st, bool matmul_only) {
  RunNetOn(st, FloatMlp(F().set.net(kStep + 1)), matmul_only);
}
void BM_NetFloat(benchmark::State& st) { RunNet(st, false); }
void BM_NetMatmulOnly(benchmark::State& st) { RunNet(st, true); }
// The same network held to the AVX2 path (the same bits as the AVX-512 path where the CPU
// has one): BM_NetFloat / BM_NetFloatAvx2 is the 64-byte vectors' gain.
void BM_NetFloatAvx2(benchmark::State& st) {
  RunNetOn(st, FloatMlp(F().set.net(kStep + 1), true, powerflex::internal::VectorIsa::kAvx2),
           false);
}
BENCHMARK(BM_NetFloat)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NetFloatAvx2)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NetMatmulOnly)->Unit(benchmark::kMicrosecond);

// An ensemble of five 8-8 networks as configs/powerflex.toml stores it (MergeEnsemble: one
// 40-40 network, block-diagonal), evaluated with each row's zero columns skipped (the
// default) and with every column (the same bits): the ratio is what the skip buys.
void RunEnsembleNet(benchmark::State& st, bool skip_zero_columns) {
  std::vector<Mlp> members;
  for (int m = 0; m < 5; ++m) {
    members.emplace_back(3, std::vector<int>{8, 8});
    members.back().InitializeNguyenWidrow(static_cast<std::uint64_t>(7 + m));
  }
  RunNetOn(st, FloatMlp(internal::MergeEnsemble(members), skip_zero_columns), false);
}
void BM_NetEnsemble5(benchmark::State& st) { RunEnsembleNet(st, true); }
void BM_NetEnsemble5Dense(benchmark::State& st) { RunEnsembleNet(st, false); }
BENCHMARK(BM_NetEnsemble5)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NetEnsemble5Dense)->Unit(benchmark::kMicrosecond);

// The machine's dense matmul rate: Eigen float GEMM, AVX2+FMA, n = 256, one thread.
void BM_GemmFloatAvx2(benchmark::State& st) {
  const int n = 256;
  const int reps = 8;
  for (auto _ : st) benchmark::DoNotOptimize(GemmAvx2(n, reps));
  st.counters["flops"] = benchmark::Counter(2.0 * n * n * n * reps,
                                            benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_GemmFloatAvx2)->Unit(benchmark::kMillisecond);

// One LM fit of phi_kStep (default network 3-8-8-1, h = 1000), warm-started from
// phi_{kStep+1} or Nguyen-Widrow; with the default stopping rules or with the stall rule
// (adp.stall_rmse_tol_g = kStallTolG over 10 LM steps, docs/performance.md); "Recommended":
// configs/powerflex.toml's fit, the kernel and the stall rule at kRecommendedStallTolG.
constexpr double kStallTolG = 1e-3;
constexpr double kRecommendedStallTolG = 1e-2;
// kernel: the trainer's fit kernel (LmTrainerOptions::fit_kernel) instead of its reference
// evaluation (Mlp, glibc tanh), set through adp.fit_kernel (true in a job).
void RunFit(benchmark::State& st, bool warm, double stall_tol_g = 0.0, int threads = 1,
            bool kernel = false) {
  const Fixture& f = F();
  Eigen::VectorXd t(f.X.cols());
  std::vector<Input> u;
  std::vector<TargetStatus> s;
  ComputeBellmanTargets(*f.model, *f.reach, Mode::kFlexible, kStep, f.X, &f.set, 2, t, &u, &s);
  FitSummary fit;
  ProblemConfig cfg = f.cfg;
  cfg.adp.stall_rmse_tol_g = stall_tol_g;
  cfg.adp.fit_kernel = kernel;
  for (auto _ : st) {
    Mlp net = FitStep(cfg, Mode::kFlexible, kStep, f.X, t, s,
                      warm ? &f.set.net(kStep + 1) : nullptr, &fit, {}, threads);
    benchmark::DoNotOptimize(net.params().data());
  }
  st.counters["lm_iterations"] = fit.iterations;  // "iterations" is Google Benchmark's own
  st.counters["train_rmse_g"] = fit.train_rmse;
}
void BM_FitWarm(benchmark::State& st) { RunFit(st, true); }
void BM_FitCold(benchmark::State& st) { RunFit(st, false); }
void BM_FitWarmStall(benchmark::State& st) { RunFit(st, true, kStallTolG); }
void BM_FitWarm2Threads(benchmark::State& st) { RunFit(st, true, 0.0, 2); }
void BM_FitColdStall(benchmark::State& st) { RunFit(st, false, kStallTolG); }
void BM_FitWarmKernel(benchmark::State& st) { RunFit(st, true, 0.0, 1, true); }
void BM_FitWarmKernel2Threads(benchmark::State& st) { RunFit(st, true, 0.0, 2, true); }
void BM_FitWarmRecommended(benchmark::State& st) {
  RunFit(st, true, kRecommendedStallTolG, 1, true);
}
void BM_FitWarmRecommended2Threads(benchmark::State& st) {
  RunFit(st, true, kRecommendedStallTolG, 2, true);
}
BENCHMARK(BM_FitWarm)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitCold)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitWarmStall)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitWarm2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FitColdStall)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitWarmKernel)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitWarmKernel2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FitWarmRecommended)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FitWarmRecommended2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();

// J^T J of the fit's shape (n = 900, P = 113): one Eigen dot product per entry (the previous
// trainer), Eigen's symmetric rank update (its blocking, hence its rounding, depends on the
// detected cache sizes), and the trainer's kernel (core/include/powerflex/core/gram.h: the
// same bits as the dot products, 3 x 4 entries per pass; 1 and 2 threads), the kernel
// held to its AVX2 path (the same bits as its AVX-512 path, where the CPU has one).
enum class GramWay { kDots, kSyrk, kKernel, kKernel2Threads, kKernelAvx2 };
void RunGram(benchmark::State& st, GramWay way) {
  const Eigen::MatrixXd J = Eigen::MatrixXd::Random(900, 113);
  Eigen::MatrixXd gram(113, 113);
  for (auto _ : st) {
    switch (way) {
      case GramWay::kDots:
        gram.setZero();
        for (Eigen::Index j = 0; j < 113; ++j) {
          for (Eigen::Index i = j; i < 113; ++i) gram(i, j) = J.col(i).dot(J.col(j));
        }
        break;
      case GramWay::kSyrk:
        gram.setZero();
        gram.selfadjointView<Eigen::Lower>().rankUpdate(J.transpose());
        break;
      case GramWay::kKernel:
        powerflex::internal::LowerGram(J, &gram, 1);
        break;
      case GramWay::kKernel2Threads:
        powerflex::internal::LowerGram(J, &gram, 2);
        break;
      case GramWay::kKernelAvx2:
        powerflex::internal::LowerGram(J, &gram, 1, powerflex::internal::VectorIsa::kAvx2);
        break;
    }
    benchmark::DoNotOptimize(gram.data());
  }
  // FLOPs of the lower triangle: P (P + 1) / 2 entries, 2 n each.
  st.counters["gflop_per_s"] = benchmark::Counter(113.0 * 114.0 / 2.0 * 2.0 * 900.0,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}
void BM_GramDots(benchmark::State& st) { RunGram(st, GramWay::kDots); }
void BM_GramSyrk(benchmark::State& st) { RunGram(st, GramWay::kSyrk); }
void BM_GramKernel(benchmark::State& st) {
  RunGram(st, GramWay::kKernel);
  st.SetLabel(powerflex::internal::ToString(powerflex::internal::BestVectorIsa()));
}
void BM_GramKernel2Threads(benchmark::State& st) { RunGram(st, GramWay::kKernel2Threads); }
void BM_GramKernelAvx2(benchmark::State& st) {
  RunGram(st, GramWay::kKernelAvx2);
  st.SetLabel(powerflex::internal::ToString(
      powerflex::internal::BestVectorIsa(powerflex::internal::VectorIsa::kAvx2)));
}
BENCHMARK(BM_GramDots)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GramSyrk)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GramKernel)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GramKernelAvx2)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_GramKernel2Threads)->Unit(benchmark::kMicrosecond)->UseRealTime();

// Reachable sets, flexible demand, UDDS 190-210 s, one thread (and two): time per step.
// reuse = false: every cell's merge recomputed (the same sets; the side-by-side base).
void RunReachable(benchmark::State& st, bool reuse, int threads) {
  const Fixture& f = F();
  const DriveCycle cycle =
      io::LoadDriveCycleCsv(std::string(POWERFLEX_DATA_DIR) + "/cycle_udds.csv").Segment(190, 210);
  const VehicleModel model(f.cfg, Prius(), cycle);
  for (auto _ : st) {
    ReachableSets r = ReachableSets::Compute(model, Mode::kFlexible, threads, {}, reuse);
    benchmark::DoNotOptimize(&r);
  }
  st.counters["steps"] = model.steps();
  st.counters["ms_per_step"] = benchmark::Counter(
      static_cast<double>(model.steps()) * 1e-3,
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
void BM_ReachablePerStep(benchmark::State& st) { RunReachable(st, true, 1); }
void BM_ReachablePerStepReference(benchmark::State& st) { RunReachable(st, false, 1); }
void BM_ReachablePerStep2Threads(benchmark::State& st) { RunReachable(st, true, 2); }
BENCHMARK(BM_ReachablePerStep)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReachablePerStepReference)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReachablePerStep2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();

// The 3-D DP (flexible demand) at the default grid, the one the grid study of docs/results.md
// settles on (dx 0.25 m, dv 0.0625 m/s, SoC 5e-4: 29 x 81 x 401 nodes), on UDDS 190-210 s:
// its last 6 steps (the terminal step and 5 inner ones) per iteration, 1 and 2 threads.
// Counters: ms per step, and the value table's memory per step.
void RunDp(benchmark::State& st, int threads) {
  static const DriveCycle cycle =
      io::LoadDriveCycleCsv(std::string(POWERFLEX_DATA_DIR) + "/cycle_udds.csv").Segment(190, 210);
  static const VehicleModel model(F().cfg, Prius(), cycle);
  static const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  constexpr int kSteps = 6;
  DpSolveReport report;
  for (auto _ : st) {
    DpValueFunction v =
        SolveDp(model, reach, Mode::kFlexible, threads, &report, {}, model.steps() - kSteps);
    benchmark::DoNotOptimize(&v);
  }
  st.counters["ms_per_step"] = benchmark::Counter(
      kSteps * 1e-3, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  st.counters["nodes_per_step"] = static_cast<double>(report.nodes_per_step);
  st.counters["mib_per_step"] =
      static_cast<double>(report.value_memory_bytes) / kSteps / (1024.0 * 1024.0);
}
void BM_DpPerStep(benchmark::State& st) { RunDp(st, 1); }
void BM_DpPerStep2Threads(benchmark::State& st) { RunDp(st, 2); }
BENCHMARK(BM_DpPerStep)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DpPerStep2Threads)->Unit(benchmark::kMillisecond)->UseRealTime();

double ThreadCpuUs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e6 + static_cast<double>(ts.tv_nsec) * 1e-3;
}

// One Algorithm-2 decision with the trained phi_{kStep+1}, on the 1000 sampled states of step
// kStep: p50 and p99 of the single decisions, wall (steady clock: includes preemption on a
// shared machine) and this thread's CPU time (excludes it). Decide (the controller's call:
// float screen + double shortlist) and internal::DecideReference (every candidate in double).
template <bool kReference>
void RunDecide(benchmark::State& st) {
  const Fixture& f = F();
  CandidateSet scratch;
  std::vector<double> wall, cpu;
  Eigen::Index i = 0;
  for (auto _ : st) {
    const State x{f.X(0, i), f.X(1, i), f.X(2, i)};
    const double c0 = ThreadCpuUs();
    const auto t0 = std::chrono::steady_clock::now();
    const Decision d =
        kReference ? internal::DecideReference(*f.model, *f.reach, Mode::kFlexible, kStep, x,
                                               &f.set, &scratch)
                   : Decide(*f.model, *f.reach, Mode::kFlexible, kStep, x, &f.set, &scratch);
    const auto t1 = std::chrono::steady_clock::now();
    const double c1 = ThreadCpuUs();
    benchmark::DoNotOptimize(d.cost);
    wall.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    cpu.push_back(c1 - c0);
    i = (i + 1) % f.X.cols();
  }
  for (auto* v : {&wall, &cpu}) std::sort(v->begin(), v->end());
  auto pct = [](const std::vector<double>& v, std::size_t num) {
    return v[std::min(v.size() - 1, v.size() * num / 100)];
  };
  st.counters["p50_us"] = pct(wall, 50);
  st.counters["p99_us"] = pct(wall, 99);
  st.counters["p50_cpu_us"] = pct(cpu, 50);
  st.counters["p99_cpu_us"] = pct(cpu, 99);
}
void BM_ControllerDecide(benchmark::State& st) { RunDecide<false>(st); }
void BM_ControllerDecideReference(benchmark::State& st) { RunDecide<true>(st); }
BENCHMARK(BM_ControllerDecide)->Unit(benchmark::kMicrosecond)->Iterations(5000);
BENCHMARK(BM_ControllerDecideReference)->Unit(benchmark::kMicrosecond)->Iterations(2000);

}  // namespace
}  // namespace powerflex::bench

BENCHMARK_MAIN();
