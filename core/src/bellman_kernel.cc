#include "powerflex/core/bellman_kernel.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "powerflex/core/adp.h"
#include "powerflex/core/check.h"
#include "powerflex/core/mlp_float.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/phi_screen.h"

namespace powerflex {
namespace internal {

// Every expression below is the one of VehicleModel::Powertrain / SocDeltaAndFuel /
// SocRate_per_s, with the same operands in the same order (only hoisted out of the loops
// where it does not depend on the loop variable), so the results are the same doubles.
PlantTables MakePlantTables(const VehicleModel& model, Mode mode, int k) {
  PlantTables t;
  const VehicleParams& p = model.vehicle();
  const EngineMap& engine = model.engine();
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  const double dt = model.dt_s();
  t.w_e = model.engine_speed_grid();
  for (double w : t.w_e) {
    const double T_e = w > 0.0 ? engine.OperatingTorque_Nm(w) : 0.0;  // Eq. (13)
    t.T_g.push_back(-(rs / (rs + rr)) * T_e);                           // Eq. (5)
    t.T_r.push_back((rr / (rs + rr)) * T_e);                            // Eq. (6)
    bool ok = w == 0.0 || (w >= engine.min_speed_rad_s() && w <= engine.max_speed_rad_s());
    double rate = 0.0;
    if (ok && w > 0.0) {
      double f = 0.0;
      if (engine.FuelRate_g_s(w, T_e, &f) == EngineQuery::kOk) {
        rate = f;  // Eq. (12)
      } else {
        ok = false;
      }
    }
    t.fuel_g.push_back(dt * rate);
    t.ok.push_back(ok ? 1 : 0);
  }
  if (mode == Mode::kFlexible) {
    t.dT = model.torque_deviation_grid();
  } else {
    t.dT = {0.0};
  }
  (void)k;
  return t;
}

void AppendCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                      const PlantTables& tables, const State& x, std::vector<int>* input_index,
                      std::vector<double>* fuel_g, std::vector<double>* next_dx,
                      std::vector<double>* next_dv, std::vector<double>* next_soc) {
  const VehicleParams& p = model.vehicle();
  const PlanPoint& plan = model.plan()[static_cast<std::size_t>(k)];
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  const double kc = p.final_drive_ratio;
  const double V = p.battery_voltage_V;
  const double R = p.battery_resistance_ohm;
  const double VV = V * V;
  const double R4 = 4.0 * R;
  const double R2Q = 2.0 * R * p.battery_capacity_As;
  const double p_max = p.MaxBatteryPower_W();
  const double dt = model.dt_s();
  const std::size_t nw = tables.w_e.size();

  const double v_actual = plan.v_mps + x.dv_mps;
  const double w_d = v_actual / p.wheel_radius_m;
  const double w_r = kc * w_d;  // Eq. (2)
  // Generator electrical power per w_e (Eqs. (3), (8)); independent of dT_d.
  double P_g[128];
  PF_CHECK(nw <= 128);
  for (std::size_t j = 0; j < nw; ++j) {
    const double w_g = ((rs + rr) * tables.w_e[j] - rr * w_r) / rs;  // Eq. (3)
    const double pg = tables.T_g[j] * w_g;
    P_g[j] = pg > 0.0 ? pg / p.generator_eff : pg * p.generator_eff;
  }
  for (std::size_t t = 0; t < tables.dT.size(); ++t) {
    const double dT = tables.dT[t];
    double dx1 = 0.0;
    double dv1 = 0.0;
    if (mode == Mode::kFlexible) model.StepFlexible(k, x.dx_m, x.dv_mps, dT, &dx1, &dv1);
    double lo = 0.0;
    double hi = 0.0;
    if (!reach.SocInterval(k + 1, dx1, dv1, &lo, &hi)) continue;  // X' outside R(k+1)
    const double tm0 = (plan.T_d_Nm + dT) / kc;
    for (std::size_t j = 0; j < nw; ++j) {
      if (!tables.ok[j]) continue;
      const double T_m = tm0 - tables.T_r[j];  // Eq. (7)
      const double pm = T_m * w_r;
      const double P_m = pm > 0.0 ? pm / p.motor_eff : pm * p.motor_eff;  // Eq. (8)
      const double P = P_m + P_g[j];
      if (!(P <= p_max)) continue;                                     // Eq. (10) solvable
      const double rate = -(V - std::sqrt(VV - R4 * P)) / R2Q;         // Eq. (10)
      const double soc1 = x.soc + dt * rate;                           // Eq. (24)
      if (!(soc1 >= lo && soc1 <= hi)) continue;
      input_index->push_back(static_cast<int>(t * nw + j));
      fuel_g->push_back(tables.fuel_g[j]);
      next_dx->push_back(dx1);
      next_dv->push_back(dv1);
      next_soc->push_back(soc1);
    }
  }
}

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
  const AdpModelSet* set = terminal ? nullptr : dynamic_cast<const AdpModelSet*>(phi_next);
  // Not a set of networks, or phi_{k+1} is its exact tail (AdpOptions::exact_tail_steps):
  // every candidate through phi_next.
  if (model.config().adp.refine_w_e || (!terminal && (set == nullptr || !set->Has(k + 1)))) {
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
    PF_CHECK(set->Has(k + 1));
    fnet = FloatMlp(set->net(k + 1));
    flexible_net = set->mode() == Mode::kFlexible;
  }
  const ProblemBounds& bounds = model.bounds();
  const std::size_t nw = tables.w_e.size();
  const std::int64_t chunk = options.chunk_samples;
  const std::int64_t chunks = (n + chunk - 1) / chunk;
  std::vector<internal::ChunkBuffers> bufs(static_cast<std::size_t>(ThreadCount(threads)));
  // The chunk's candidates through the screen, one group per sample; false if it does not
  // apply to the set.
  auto screen = [&](internal::ChunkBuffers& b, Eigen::Index samples) {
    internal::ScreenCandidates sc;
    sc.dx = b.dx.data();
    sc.dv = b.dv.data();
    sc.soc = b.soc.data();
    sc.fuel = b.fuel.data();
    sc.group_begin = b.begin.data();
    sc.groups = static_cast<std::size_t>(samples);
    return internal::ScreenedPhiValues(*set, k + 1, sc, b.value.data(), &b.stats);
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
          const double ls = set->log_scale_g();
          const bool clamp = set->clamp_nonnegative();
          for (std::size_t c = 0; c < m; ++c) {
            // As AdpModelSet::Evaluate: output map, inverse log map, clamp at 0.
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
