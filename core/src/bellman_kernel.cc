#include "powerflex/core/bellman_kernel.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "powerflex/core/check.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/mlp_float.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/phi_screen.h"
#include "powerflex/core/plant_tables.h"

namespace powerflex {
namespace internal {
namespace {

struct ChunkBuffers {
  std::vector<int> index;
  std::vector<double> fuel, dx, dv, soc, value;
  std::vector<std::size_t> begin;
  ScreenStats stats;
  std::vector<float> in, out;
  Eigen::Matrix3Xd next;
  void Clear() {
    index.clear();
    fuel.clear();
    dx.clear();
    dv.clear();
    soc.clear();
    begin.clear();
  }
};

}  // namespace
}  // namespace internal

void ComputeBellmanTargets(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                           int k, const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                           const CostToGo* phi_next, int threads,
                           Eigen::Ref<Eigen::VectorXd> targets, std::vector<Input>* argmin,
                           std::vector<TargetStatus>* status) {
  ComputeBellmanTargetsWith(BellmanKernelOptions{}, model, reach, mode, k, states, phi_next,
                            threads, targets, argmin, status);
}

void internal::ComputeBellmanTargetsReference(const VehicleModel& model,
                                              const ReachableSets& reach, Mode mode, int k,
                                              const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                                              const CostToGo* phi_next, int threads,
                                              Eigen::Ref<Eigen::VectorXd> targets,
                                              std::vector<Input>* argmin,
                                              std::vector<TargetStatus>* status) {
  const Eigen::Index n = states.cols();
  PF_CHECK(targets.size() == n);
  PF_CHECK(k + 1 == model.steps() || phi_next != nullptr);
  argmin->assign(static_cast<std::size_t>(n), Input{});
  status->assign(static_cast<std::size_t>(n), TargetStatus::kOk);
  std::vector<CandidateSet> scratch(static_cast<std::size_t>(ThreadCount(threads)));
  ParallelForWithThread(
      0, n, threads,
      [&](int thread, std::int64_t i) {
        const State x{states(0, i), states(1, i), states(2, i)};
        const Decision d =
            DecideReference(model, reach, mode, k, x, phi_next,
                            &scratch[static_cast<std::size_t>(thread)]);
        const std::size_t si = static_cast<std::size_t>(i);
        if (!d.found) {
          targets(i) = std::numeric_limits<double>::quiet_NaN();
          (*status)[si] = scratch[static_cast<std::size_t>(thread)].size() == 0
                              ? TargetStatus::kNoAdmissibleInput
                              : TargetStatus::kNonFinite;
          return;
        }
        targets(i) = d.cost;  // Eq. (36)
        (*argmin)[si] = d.u;
        if (!std::isfinite(d.cost)) (*status)[si] = TargetStatus::kNonFinite;
      },
      8);
}

void ComputeBellmanTargetsWith(const BellmanKernelOptions& options, const VehicleModel& model,
                               const ReachableSets& reach, Mode mode, int k,
                               const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                               const CostToGo* phi_next, int threads,
                               Eigen::Ref<Eigen::VectorXd> targets, std::vector<Input>* argmin,
                               std::vector<TargetStatus>* status) {
  const Eigen::Index n = states.cols();
  PF_CHECK(targets.size() == n);
  PF_CHECK(k + 1 == model.steps() || phi_next != nullptr);
  PF_CHECK(options.chunk_samples >= 1 && options.chunk_samples <= 64);
  argmin->assign(static_cast<std::size_t>(n), Input{});
  status->assign(static_cast<std::size_t>(n), TargetStatus::kOk);
  const bool terminal = k + 1 == model.steps();
  const NetworkView view = terminal ? NetworkView{} : phi_next->NetworkAt(k + 1);
  // phi_{k+1} not a network (DP tables, ECMS, or an AdpModelSet's exact tail,
  // AdpOptions::exact_tail_steps): every candidate through phi_next.
  if (model.config().adp.refine_w_e || (!terminal && !view)) {
    internal::ComputeBellmanTargetsReference(model, reach, mode, k, states, phi_next, threads,
                                             targets, argmin, status);
    return;
  }
  const internal::PlantTables tables = internal::MakePlantTables(model, mode, k);
  // The screen (phi_screen.h) where it applies; a log-scaled set falls through to kDouble.
  const bool screened = !terminal && options.precision == KernelPrecision::kDoubleScreened;
  const bool use_float = !terminal && options.precision == KernelPrecision::kFloat;
  FloatMlp fnet;
  bool flexible_net = false;
  if (use_float) {
    PF_CHECK(view);
    fnet = FloatMlp(*view.net);
    flexible_net = !view.soc_only;
  }
  const ProblemBounds& bounds = model.bounds();
  const std::size_t nw = tables.w_e.size();
  const std::int64_t chunk = options.chunk_samples;
  const std::int64_t chunks = (n + chunk - 1) / chunk;
  std::vector<internal::ChunkBuffers> bufs(static_cast<std::size_t>(ThreadCount(threads)));
  // The chunk's candidates through the screen, one group per sample; false if it does not
  // apply to phi_{k+1} (a log-scaled network).
  auto screen = [&](internal::ChunkBuffers& b, Eigen::Index samples) {
    internal::ScreenCandidates sc;
    sc.dx = b.dx.data();
    sc.dv = b.dv.data();
    sc.soc = b.soc.data();
    sc.fuel = b.fuel.data();
    sc.group_begin = b.begin.data();
    sc.groups = static_cast<std::size_t>(samples);
    return internal::ScreenedPhiValues(*phi_next, k + 1, sc, b.value.data(), &b.stats);
  };
  ParallelForWithThread(
      0, chunks, threads,
      [&](int thread, std::int64_t ci) {
        internal::ChunkBuffers& b = bufs[static_cast<std::size_t>(thread)];
        b.Clear();
        const Eigen::Index s0 = ci * chunk;
        const Eigen::Index s1 = std::min<Eigen::Index>(n, s0 + chunk);
        for (Eigen::Index i = s0; i < s1; ++i) {
          b.begin.push_back(b.index.size());
          const State x{states(0, i), states(1, i), states(2, i)};
          internal::AppendCandidates(model, reach, mode, k, tables, x, &b.index, &b.fuel, &b.dx,
                                     &b.dv, &b.soc);
        }
        b.begin.push_back(b.index.size());
        const std::size_t m = b.index.size();
        b.value.resize(m);
        if (terminal) {
          for (std::size_t c = 0; c < m; ++c) {
            b.value[c] = TerminalPenalty(State{b.dx[c], b.dv[c], b.soc[c]}, bounds, mode);
          }
        } else if (screened && screen(b, s1 - s0)) {
          // b.value written by the screen
        } else if (use_float) {
          const long lanes = FloatMlp::kLanes;
          const long padded = (static_cast<long>(m) + lanes - 1) / lanes * lanes;
          const MlpNormalization& norm = fnet.normalization();
          const int in_rows = fnet.inputs();
          b.in.assign(static_cast<std::size_t>(in_rows * padded), 0.0f);
          b.out.resize(static_cast<std::size_t>(padded));
          float* in = b.in.data();
          if (flexible_net) {
            const double o0 = norm.input_offset(0), s0n = norm.input_scale(0);
            const double o1 = norm.input_offset(1), s1n = norm.input_scale(1);
            const double o2 = norm.input_offset(2), s2n = norm.input_scale(2);
            for (std::size_t c = 0; c < m; ++c) {
              in[c] = static_cast<float>((b.dx[c] - o0) / s0n);
              in[padded + static_cast<long>(c)] = static_cast<float>((b.dv[c] - o1) / s1n);
              in[2 * padded + static_cast<long>(c)] = static_cast<float>((b.soc[c] - o2) / s2n);
            }
          } else {
            const double o = norm.input_offset(0), s = norm.input_scale(0);
            for (std::size_t c = 0; c < m; ++c) in[c] = static_cast<float>((b.soc[c] - o) / s);
          }
          fnet.EvaluateNormalized(in, padded, padded, b.out.data());
          const double ls = view.log_scale_g;
          const bool clamp = view.clamp_nonnegative;
          for (std::size_t c = 0; c < m; ++c) {
            // As EvaluateNetworkView: output map, inverse log map, clamp at 0.
            double v = norm.output_offset + norm.output_scale * static_cast<double>(b.out[c]);
            if (ls > 0.0) v = ls * std::exp(std::min(v, 50.0)) - ls;
            if (clamp) v = std::max(v, 0.0);
            b.value[c] = v;
          }
        } else {
          if (b.next.cols() < static_cast<Eigen::Index>(m)) {
            b.next.resize(3, static_cast<Eigen::Index>(m));
          }
          for (std::size_t c = 0; c < m; ++c) {
            b.next.col(static_cast<Eigen::Index>(c)) << b.dx[c], b.dv[c], b.soc[c];
          }
          Eigen::Map<Eigen::VectorXd> val(b.value.data(), static_cast<Eigen::Index>(m));
          phi_next->Evaluate(k + 1, b.next.leftCols(static_cast<Eigen::Index>(m)), val);
        }
        for (Eigen::Index i = s0; i < s1; ++i) {
          const std::size_t lo = b.begin[static_cast<std::size_t>(i - s0)];
          const std::size_t hi = b.begin[static_cast<std::size_t>(i - s0) + 1];
          const std::size_t si = static_cast<std::size_t>(i);
          if (lo == hi) {
            targets(i) = std::numeric_limits<double>::quiet_NaN();
            (*status)[si] = TargetStatus::kNoAdmissibleInput;
            continue;
          }
          double best = std::numeric_limits<double>::infinity();
          std::size_t arg = hi;
          for (std::size_t c = lo; c < hi; ++c) {
            const double cost = b.fuel[c] + b.value[c];  // Eq. (36)
            if (cost < best) {
              best = cost;
              arg = c;
            }
          }
          if (arg == hi) {
            targets(i) = std::numeric_limits<double>::quiet_NaN();
            (*status)[si] = TargetStatus::kNonFinite;
            continue;
          }
          const std::size_t u = static_cast<std::size_t>(b.index[arg]);
          targets(i) = best;
          (*argmin)[si] = Input{tables.w_e[u % nw], tables.dT[u / nw]};
          if (!std::isfinite(best)) (*status)[si] = TargetStatus::kNonFinite;
        }
      },
      1);
  if (options.screen_stats != nullptr) {
    for (const internal::ChunkBuffers& b : bufs) options.screen_stats->Add(b.stats);
  }
}

}  // namespace powerflex
