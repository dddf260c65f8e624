// Per-iteration trace of every step's Levenberg-Marquardt fit in Algorithm 1 (the same loop as
// TrainAdp: draw, targets, FitStep warm-started from phi_{k+1}), for measuring stopping rules.
//
//   powerflex_fit_trace CONFIG CYCLE_CSV FROM_S TO_S fixed|flexible OUT_CSV [THREADS]
//
// OUT_CSV: one row per accepted LM step: step, iteration, e_d, e_w, alpha, beta, gamma,
// objective, mu, step_rms, train_rmse_g; then per step a row with iteration -1 carrying the
// summary (termination in `mu`'s column as its enum value, holdout RMSE in train_rmse_g, the
// fit's wall time in ms in `objective`).

#include <chrono>
#include <cstdio>
#include <exception>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"
#include "step_data.h"

int main(int argc, char** argv) {
  using namespace powerflex;
  if (argc < 7) {
    std::cerr << "usage: powerflex_fit_trace CONFIG CYCLE_CSV FROM_S TO_S fixed|flexible OUT_CSV "
                 "[THREADS]\n";
    return 2;
  }
  try {
    const ProblemConfig cfg = io::LoadConfigToml(argv[1]);
    if (cfg.adp.exact_tail_steps > 0) {
      // This traces the fits of Algorithm 1 with a network at every step.
      std::cerr << argv[1] << ": adp.exact_tail_steps = " << cfg.adp.exact_tail_steps
                << ": fit_trace traces the plain method; set it to 0\n";
      return 2;
    }
    const DriveCycle cycle =
        io::LoadDriveCycleCsv(argv[2]).Segment(std::stod(argv[3]), std::stod(argv[4]));
    const std::string mode_s = argv[5];
    if (mode_s != "fixed" && mode_s != "flexible") {
      std::cerr << "powerflex_fit_trace: mode '" << mode_s << "': expected fixed or flexible\n";
      return 2;
    }
    const Mode mode = mode_s == "fixed" ? Mode::kFixed : Mode::kFlexible;
    const int threads = argc > 7 ? std::stoi(argv[7]) : 2;
    const VehicleModel model(cfg,
                             bench::PriusEngine(),
                             cycle);
    const ReachableSets reach = ReachableSets::Compute(model, mode, threads);
    const int n = model.steps();
    AdpModelSet set(mode, n, cfg.adp.clamp_nonnegative, cfg.adp.target_log_scale_g);
    std::ofstream out(argv[6]);
    out << "step,iteration,e_d,e_w,alpha,beta,gamma,objective,mu,step_rms,train_rmse_g\n";
    out << std::setprecision(10);
    for (int k = n - 1; k >= 0; --k) {
      const bench::StepData step_data = bench::DrawAndTarget(cfg, model, reach, mode, k, set, threads);
      const Eigen::Matrix3Xd& X = step_data.X;
      const Eigen::VectorXd& targets = step_data.targets;
      const std::vector<TargetStatus>& status = step_data.status;
      FitSummary fit;
      const Mlp* warm = k + 1 < n ? &set.net(k + 1) : nullptr;
      const auto t0 = std::chrono::steady_clock::now();
      Mlp net = FitStep(cfg, mode, k, X, targets, status, warm, &fit, [&](const LmIteration& it) {
        out << k << ',' << it.iteration << ',' << it.e_d << ',' << it.e_w << ',' << it.alpha << ','
            << it.beta << ',' << it.gamma << ',' << it.objective << ',' << it.mu << ','
            << it.step_rms << ',' << it.train_rmse << '\n';
      }, threads);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      out << k << ",-1," << fit.iterations << ",0,0,0," << fit.effective_params << ',' << ms << ','
          << static_cast<int>(fit.termination) << ",0," << fit.holdout_rmse << '\n';
      set.Set(k, std::move(net), fit);
      std::cerr << "step " << k << ": " << fit.BriefReport() << " (" << ms << " ms)\n";
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "powerflex_fit_trace: " << e.what() << '\n';
    return 1;
  }
}
