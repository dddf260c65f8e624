#pragma once
// Shared test helpers.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdint>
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

}  // namespace powerflex::test

#include "powerflex/core/config.h"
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

}  // namespace powerflex::test
