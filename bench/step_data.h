#pragma once
// One step of Algorithm 1 up to its fit, as TrainAdp runs it (draw in R(k), Bellman targets
// through phi_{k+1} of `set`, none at the last step): shared by the bench tools that fit step
// by step (fit_trace.cc, fit_problem.cc).

#include <Eigen/Core>
#include <vector>

#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/io/engine_data_loader.h"

namespace powerflex::bench {

// The bundled Prius engine map (POWERFLEX_DATA_DIR: the bench tools' data directory).
inline EngineMapData PriusEngine() {
  const std::string d = POWERFLEX_DATA_DIR;
  return io::LoadEngineMapData(d + "/fc_prius_jpn_fuel_map.csv", d + "/fc_prius_jpn_max_torque.csv");
}

struct StepData {
  Eigen::Matrix3Xd X;
  Eigen::VectorXd targets;
  std::vector<TargetStatus> status;
};

inline StepData DrawAndTarget(const ProblemConfig& cfg, const VehicleModel& model,
                              const ReachableSets& reach, Mode mode, int k,
                              const AdpModelSet& set, int threads) {
  StepData s;
  s.X = DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed);
  s.targets.resize(s.X.cols());
  std::vector<Input> argmin;
  ComputeBellmanTargets(model, reach, mode, k, s.X, k + 1 < model.steps() ? &set : nullptr,
                        threads, s.targets, &argmin, &s.status);
  return s;
}

}  // namespace powerflex::bench
