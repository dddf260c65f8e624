#pragma once
// Shared test helpers.

#include <gtest/gtest.h>

#include <Eigen/Dense>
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

}  // namespace powerflex::test
