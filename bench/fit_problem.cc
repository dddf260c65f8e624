// One step's fit as a self-contained problem, and powerflex's own times on it, for the fit's
// peer (bench/fit_peer.py: the same network and data with SciPy's least_squares, MINPACK LM).
//
//   powerflex_fit_problem CONFIG CYCLE_CSV FROM_S TO_S STEP OUT_JSON
//
// Runs Algorithm 1 (flexible demand, the config's fit settings, 2 threads for the targets)
// from the last step down to STEP + 1, then prepares step STEP's fit exactly as FitStep does
// (PrepareFit: warm start from phi_{STEP+1}). OUT_JSON holds the problem (layer sizes, the
// starting parameters in the Mlp's layout, the normalisation, the training inputs in physical
// units and targets) and, for the reference evaluation and the fit kernel at 1 and 2 threads,
// the best wall time of 3 fits, their LM iterations and the training RMSE they reach (g).

#include <algorithm>
#include <chrono>
#include <exception>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"
#include "step_data.h"

int main(int argc, char** argv) {
  using namespace powerflex;
  if (argc != 7) {
    std::cerr << "usage: powerflex_fit_problem CONFIG CYCLE_CSV FROM_S TO_S STEP OUT_JSON\n";
    return 2;
  }
  try {
    const ProblemConfig cfg = io::LoadConfigToml(argv[1]);
    if (cfg.adp.exact_tail_steps > 0 || cfg.adp.ensemble_size != 1) {
      std::cerr << argv[1] << ": fit_problem needs one network per step (exact_tail_steps = 0, "
                              "ensemble_size = 1)\n";
      return 2;
    }
    const DriveCycle cycle =
        io::LoadDriveCycleCsv(argv[2]).Segment(std::stod(argv[3]), std::stod(argv[4]));
    const Mode mode = Mode::kFlexible;
    const VehicleModel model(cfg,
                             bench::PriusEngine(),
                             cycle);
    const int n = model.steps();
    const int step = std::stoi(argv[5]);
    if (step < 0 || step >= n - 1) {
      std::cerr << "powerflex_fit_problem: STEP " << step << " must be in [0, " << n - 2
                << "] (it needs phi_{STEP+1})\n";
      return 2;
    }
    const int threads = 2;
    const ReachableSets reach = ReachableSets::Compute(model, mode, threads);
    AdpModelSet set(mode, n, cfg.adp.clamp_nonnegative, cfg.adp.target_log_scale_g);
    for (int k = n - 1; k >= step; --k) {
      const bench::StepData step_data = bench::DrawAndTarget(cfg, model, reach, mode, k, set, threads);
      const Eigen::Matrix3Xd& X = step_data.X;
      const Eigen::VectorXd& targets = step_data.targets;
      const std::vector<TargetStatus>& status = step_data.status;
      const Mlp* warm = k + 1 < n ? &set.net(k + 1) : nullptr;
      if (k > step) {
        FitSummary fit;
        set.Set(k, FitStep(cfg, mode, k, X, targets, status, warm, &fit, {}, threads), fit);
        std::cerr << "step " << k << " fitted\n";
        continue;
      }
      const FitProblem problem = PrepareFit(cfg, mode, k, X, targets, status, warm);
      const Mlp& start = problem.start.front();
      nlohmann::json out;
      out["config"] = argv[1];
      out["cycle"] = argv[2];
      out["from_s"] = std::stod(argv[3]);
      out["to_s"] = std::stod(argv[4]);
      out["step"] = step;
      out["layer_sizes"] = start.layer_sizes();
      out["params"] = std::vector<double>(start.params().data(),
                                          start.params().data() + start.params().size());
      const MlpNormalization& norm = start.normalization();
      out["input_offset"] = std::vector<double>(norm.input_offset.data(),
                                                norm.input_offset.data() + norm.input_offset.size());
      out["input_scale"] = std::vector<double>(norm.input_scale.data(),
                                               norm.input_scale.data() + norm.input_scale.size());
      out["output_offset"] = norm.output_offset;
      out["output_scale"] = norm.output_scale;
      std::vector<std::vector<double>> xs;
      for (Eigen::Index i = 0; i < problem.X_train.rows(); ++i) {
        const Eigen::VectorXd row = problem.X_train.row(i).transpose();  // input i, per sample
        xs.emplace_back(row.data(), row.data() + row.size());
      }
      out["X_train"] = xs;
      out["y_train"] = std::vector<double>(problem.y_train.data(),
                                           problem.y_train.data() + problem.y_train.size());
      LmTrainerOptions lm = TrainerOptions(cfg.adp);
      for (bool kernel : {false, true}) {
        for (int t : {1, 2}) {
          lm.fit_kernel = kernel;
          lm.threads = t;
          double best = 1e300;
          FitSummary fit;
          for (int rep = 0; rep < 3; ++rep) {
            Mlp net = start;
            const auto t0 = std::chrono::steady_clock::now();
            fit = TrainLm(problem.X_train, problem.y_train, problem.X_holdout, problem.y_holdout,
                          lm, &net);
            best = std::min(best, std::chrono::duration<double>(
                                      std::chrono::steady_clock::now() - t0).count());
          }
          const std::string key = std::string(kernel ? "kernel" : "reference") + "_" +
                                  std::to_string(t) + "thread" + (t > 1 ? "s" : "");
          out["powerflex"][key] = {{"seconds", best},
                                   {"iterations", fit.iterations},
                                   {"train_rmse_g", fit.train_rmse},
                                   {"termination", ToString(fit.termination)}};
          std::cerr << key << ": " << best * 1e3 << " ms, " << fit.BriefReport() << '\n';
        }
      }
      std::ofstream f(argv[6]);
      f << out.dump() << '\n';
      if (!f) throw std::runtime_error(std::string(argv[6]) + ": cannot write");
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "powerflex_fit_problem: " << e.what() << '\n';
    return 1;
  }
}
