#pragma once
// Shared test helpers.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <string>

namespace powerflex::test {

/// Element-wise |a - b| <= tol, with NaN == NaN and equal infinities counting as equal.
/// Shapes must match. On failure the message names the first differing entry.
::testing::AssertionResult CompareMatrices(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                           const Eigen::Ref<const Eigen::MatrixXd>& b,
                                           double tol);

/// Path of a file in the vendored data/ directory.
std::string DataPath(const std::string& name);

/// A fresh empty temporary directory, removed at program exit is NOT guaranteed.
std::string MakeTempDir(const std::string& prefix);

/// The whole content of a file, bytes as they are ("" when it cannot be read).
std::string ReadFile(const std::string& path);

/// Polls `done` every 10 ms until it is true or `seconds` have passed; its last answer.
/// (For what other threads or processes do: discovery, delivery, an exit.)
bool WaitFor(const std::function<bool()>& done, int seconds);

}  // namespace powerflex::test

#include "powerflex/core/config.h"
#include "powerflex/core/cost_to_go.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"

namespace powerflex::test {

/// The vendored Prius engine data (data/fc_prius_jpn_*.csv).
const EngineMapData& PriusEngine();

/// A cycle from explicit speeds (dt = 1 s unless given).
DriveCycle MakeCycle(std::vector<double> speeds_mps, double dt_s = 1.0,
                     const std::string& name = "test");

/// The vendored UDDS cycle (data/cycle_udds.csv) cut to [from_s, to_s].
DriveCycle UddsWindow(double from_s, double to_s);

/// A rows x cols matrix uniform in [lo, hi): column j from CounterRng(seed, stream, j), so it
/// does not depend on the order it is drawn in.
Eigen::MatrixXd UniformColumns(Eigen::Index rows, Eigen::Index cols, double lo, double hi,
                               std::uint64_t seed, std::uint64_t stream);

/// Whether reading V_k at x is exact (core/dp.h): every grid corner of positive
/// interpolation weight around x finite. A bracket search of its own, not dp.cc's; false
/// outside the grid.
bool ExactReading(const DpValueFunction& v, int k, const State& x);

/// phi_k(X) = a * (0.6 - SoC) + b * (dx^2 + dv^2): a cost-to-go that needs no training and
/// knows nothing of the terminal set (a deliberately poor one, for the rollout's tests; any
/// one, for tests of what a controller does with the phi it is given).
class QuadraticCost final : public CostToGo {
 public:
  QuadraticCost(double a, double b) : a_(a), b_(b) {}
  void Evaluate(int, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override {
    for (Eigen::Index i = 0; i < X.cols(); ++i) {
      out(i) = a_ * (0.6 - X(2, i)) + b_ * (X(0, i) * X(0, i) + X(1, i) * X(1, i));
    }
  }

 private:
  double a_;
  double b_;
};

}  // namespace powerflex::test
