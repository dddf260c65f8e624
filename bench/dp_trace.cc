// The flexible DP's closed loop traced against its own tables (docs/results.md, the grid
// study): per step the state, the input, the table's V_k(x_k), the cost the loop then really
// paid to the end, and the one-step Bellman residual fuel_k + V_{k+1}(x_{k+1}) - V_k(x_k)
// along the path, with how many interpolation corners of positive weight around x_k are +inf
// (DpValueFunction::InfiniteCorners). A table
// that promises less than its loop pays (a positive gap that opens at steps with infinite
// corners) is optimistic at the edge of its tabulated set.
//
//   powerflex_dp_trace CONFIG CYCLE FROM_S TO_S [--vehicle K] [--resample-dt D] [--threads T]
//
// CONFIG must set fuel_comp.kappa_g_per_unit_soc when fuel_comp.in_objective is on (e.g. a
// config written by bench/dp_grid_study.py). The loop decides as `powerflex solve --method dp`
// does (dp.rollout_candidates of the config).
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "powerflex/core/controller.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"

namespace {

using namespace powerflex;

int Run(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr,
                 "usage: powerflex_dp_trace CONFIG CYCLE FROM_S TO_S [--vehicle K] "
                 "[--resample-dt D] [--threads T]\n");
    return 2;
  }
  io::CycleLoadOptions copt;
  int threads = 2;
  if ((argc - 5) % 2 != 0) {
    std::fprintf(stderr, "powerflex_dp_trace: option %s has no value\n", argv[argc - 1]);
    return 2;
  }
  for (int a = 5; a + 1 < argc; a += 2) {
    if (!std::strcmp(argv[a], "--vehicle")) {
      copt.vehicle = std::stoi(argv[a + 1]);
    } else if (!std::strcmp(argv[a], "--resample-dt")) {
      copt.resample_dt_s = std::stod(argv[a + 1]);
    } else if (!std::strcmp(argv[a], "--threads")) {
      threads = std::stoi(argv[a + 1]);
    } else {
      std::fprintf(stderr, "powerflex_dp_trace: unknown option %s\n", argv[a]);
      return 2;
    }
  }
  const ProblemConfig cfg = io::LoadConfigToml(argv[1]);
  const DriveCycle cycle =
      io::LoadDriveCycleCsv(argv[2], copt).Segment(std::stod(argv[3]), std::stod(argv[4]));
  const std::string data = POWERFLEX_DATA_DIR;
  const EngineMapData engine = io::LoadEngineMapData(data + "/fc_prius_jpn_fuel_map.csv",
                                                     data + "/fc_prius_jpn_max_torque.csv");
  const VehicleModel model(cfg, engine, cycle);
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, threads);
  const DpValueFunction f = SolveDp(model, reach, mode, threads, nullptr);
  ClosedLoopOptions loop;
  loop.rollout_candidates = cfg.dp.rollout_candidates;
  const RolloutResult r = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), f, loop);
  if (!r.feasible) {
    std::fprintf(stderr, "powerflex_dp_trace: the loop failed: %s\n", r.reason.c_str());
    return 3;
  }
  const int n = model.steps();
  const double total = r.fuel_g + r.terminal_penalty_g;
  std::printf("J %.4f g (fuel %.4f, psi %.4f); table V_0(x_0) %.4f g\n", total, r.fuel_g,
              r.terminal_penalty_g, f.Value(0, r.trajectory[0].x));
  std::printf("  k      dx      dv     soc   w_e   dT_d     V_k    to go      gap  residual inf\n");
  for (int k = 0; k < n; ++k) {
    const TrajectoryPoint& p = r.trajectory[static_cast<std::size_t>(k)];
    const TrajectoryPoint& q = r.trajectory[static_cast<std::size_t>(k) + 1];
    const double v = f.Value(k, p.x);
    const double next = k + 1 < n ? f.Value(k + 1, q.x) : TerminalPenalty(q.x, model.bounds(), mode);
    const double to_go = total - p.fuel_cum_g;
    std::printf("%3d %7.3f %7.3f %.4f %5.0f %6.0f %8.4f %8.4f %+8.4f %+9.4f %3d\n", k, p.x.dx_m,
                p.x.dv_mps, p.x.soc, p.u.w_e_rad_s, p.u.dT_Nm, v, to_go, to_go - v,
                (q.fuel_cum_g - p.fuel_cum_g) + next - v, f.InfiniteCorners(k, p.x));
  }
  const State& e = r.trajectory.back().x;
  std::printf("end %7.3f %7.3f %.4f\n", e.dx_m, e.dv_mps, e.soc);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "powerflex_dp_trace: %s\n", e.what());
    return 1;
  }
}
