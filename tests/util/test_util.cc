#include "test_util.h"

#include "powerflex/core/rng.h"
#include "powerflex/io/cycle_loader.h"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

namespace powerflex::test {

::testing::AssertionResult CompareMatrices(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                           const Eigen::Ref<const Eigen::MatrixXd>& b,
                                           double tol) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure() << "shape " << a.rows() << "x" << a.cols()
                                         << " != " << b.rows() << "x" << b.cols();
  }
  for (Eigen::Index j = 0; j < a.cols(); ++j) {
    for (Eigen::Index i = 0; i < a.rows(); ++i) {
      const double x = a(i, j);
      const double y = b(i, j);
      if (std::isnan(x) && std::isnan(y)) continue;
      if (std::isinf(x) || std::isinf(y)) {
        if (x == y) continue;
      } else if (std::abs(x - y) <= tol) {
        continue;
      }
      std::ostringstream os;
      os.precision(17);
      os << "entry (" << i << ", " << j << "): " << x << " vs " << y << ", |diff| = "
         << std::abs(x - y) << " > tol " << tol;
      return ::testing::AssertionFailure() << os.str();
    }
  }
  return ::testing::AssertionSuccess();
}

std::string DataPath(const std::string& name) {
  return std::string(POWERFLEX_DATA_DIR) + "/" + name;
}

std::string MakeTempDir(const std::string& prefix) {
  std::string pattern =
      (std::filesystem::temp_directory_path() / (prefix + "-XXXXXX")).string();
  std::vector<char> buf(pattern.begin(), pattern.end());
  buf.push_back('\0');
  if (mkdtemp(buf.data()) == nullptr) throw std::runtime_error("mkdtemp failed for " + pattern);
  return std::string(buf.data());
}

std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

bool WaitFor(const std::function<bool()>& done, int seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return done();
}

}  // namespace powerflex::test

#include "powerflex/io/engine_data_loader.h"

namespace powerflex::test {

const EngineMapData& PriusEngine() {
  static const EngineMapData data = io::LoadEngineMapData(
      DataPath("fc_prius_jpn_fuel_map.csv"), DataPath("fc_prius_jpn_max_torque.csv"));
  return data;
}

DriveCycle MakeCycle(std::vector<double> speeds_mps, double dt_s, const std::string& name) {
  DriveCycle c;
  c.name = name;
  c.time_step_s = dt_s;
  c.speed_mps = std::move(speeds_mps);
  return c;
}

DriveCycle UddsWindow(double from_s, double to_s) {
  return io::LoadDriveCycleCsv(DataPath("cycle_udds.csv")).Segment(from_s, to_s);
}

Eigen::MatrixXd UniformColumns(Eigen::Index rows, Eigen::Index cols, double lo, double hi,
                               std::uint64_t seed, std::uint64_t stream) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    CounterRng rng(seed, stream, static_cast<std::uint64_t>(j));
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = rng.Uniform(lo, hi);
  }
  return m;
}

bool ExactReading(const DpValueFunction& v, int k, const State& x) {
  const DpGrid& g = v.grid();
  // The node indices of positive weight around y: one on a node, two between nodes.
  auto corners = [](const std::vector<double>& nodes, double y, std::vector<std::size_t>* out) {
    out->clear();
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      if (nodes[i] == y) {
        out->push_back(i);
        return;
      }
      if (i + 1 < nodes.size() && nodes[i] < y && y < nodes[i + 1]) {
        out->push_back(i);
        out->push_back(i + 1);
        return;
      }
    }
  };
  std::vector<std::size_t> ix;
  std::vector<std::size_t> iv;
  std::vector<std::size_t> is;
  corners(g.dx_m, g.dx_m.size() == 1 ? g.dx_m[0] : x.dx_m, &ix);
  corners(g.dv_mps, g.dv_mps.size() == 1 ? g.dv_mps[0] : x.dv_mps, &iv);
  std::vector<double> soc_nodes;
  for (int s = 0; s < g.nsoc; ++s) soc_nodes.push_back(g.soc_lo + s * g.soc_step);
  corners(soc_nodes, x.soc, &is);
  if (ix.empty() || iv.empty() || is.empty()) return false;
  for (std::size_t a : ix) {
    for (std::size_t b : iv) {
      for (std::size_t c : is) {
        if (!std::isfinite(v.At(k, a, b, static_cast<int>(c)))) return false;
      }
    }
  }
  return true;
}

}  // namespace powerflex::test
