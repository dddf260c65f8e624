// One step's Bellman targets as a self-contained problem, and powerflex's own target kernels
// timed on it, for the kernel's peer (bench/target_peer.py: the same network and candidates
// in PyTorch).
//
//   powerflex_target_problem OUT_DIR
//
// The problem is the kernel benchmarks' (kernels_bench.cc): configs/paper.toml's defaults,
// UDDS 190-198 s, flexible demand, phi_0..phi_7 trained by Algorithm 1, the 1000 samples of
// step 2 against phi_3, every grid candidate (46 w_e x 31 dT_d = 1426 per sample). The peer
// is given the plant's step for free: for every (sample, candidate) OUT_DIR holds the next
// state X' (next.f64, 3 doubles), the stage fuel (fuel.f64) and whether the candidate is
// admissible (ok.u8: the plant step is feasible and X' is in R(3)), each in sample-major
// order, and target_problem.json the network phi_3 (Mlp layout, normalisation, the clamp at
// 0), the sizes, powerflex's targets (the default kernel, kDoubleScreened) and the best of 5
// wall times of powerflex's kernels at 1 and 2 threads: the default (double, screened) and
// the float kernel. Those times include the plant step the peer does not do.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/bellman_kernel.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/engine_data_loader.h"
#include "step_data.h"

namespace {

template <typename T>
void WriteRaw(const std::string& path, const std::vector<T>& v) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(T)));
  if (!f) throw std::runtime_error(path + ": cannot write");
}

}  // namespace

int main(int argc, char** argv) {
  using namespace powerflex;
  if (argc != 2) {
    std::cerr << "usage: powerflex_target_problem OUT_DIR\n";
    return 2;
  }
  try {
    const std::string dir = argv[1];
    const int k = 2;
    const ProblemConfig cfg;  // configs/paper.toml (ConfigLoaderTest.PaperTomlEqualsDefaults)
    const std::string d = POWERFLEX_DATA_DIR;
    const DriveCycle cycle = io::LoadDriveCycleCsv(d + "/cycle_udds.csv").Segment(190, 198);
    const VehicleModel model(cfg,
                             bench::PriusEngine(),
                             cycle);
    const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
    const AdpModelSet set = TrainAdp(model, reach, Mode::kFlexible, 2, nullptr);
    const Eigen::Matrix3Xd X = DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed);
    const auto S = static_cast<std::size_t>(X.cols());
    const std::vector<double>& ws = model.engine_speed_grid();
    const std::vector<double>& dts = model.torque_deviation_grid();
    const std::size_t G = ws.size() * dts.size();

    std::vector<double> next(S * G * 3, 0.0);
    std::vector<double> fuel(S * G, 0.0);
    std::vector<std::uint8_t> ok(S * G, 0);
    std::size_t admissible = 0;
    for (std::size_t i = 0; i < S; ++i) {
      const State x{X(0, static_cast<Eigen::Index>(i)), X(1, static_cast<Eigen::Index>(i)),
                    X(2, static_cast<Eigen::Index>(i))};
      std::size_t c = i * G;
      for (double dT : dts) {
        for (double w : ws) {
          const StepResult r = model.Step(k, x, Input{w, dT});
          if (r.feasible() && reach.Contains(k + 1, r.next)) {
            ok[c] = 1;
            fuel[c] = r.fuel_g;
            next[3 * c] = r.next.dx_m;
            next[3 * c + 1] = r.next.dv_mps;
            next[3 * c + 2] = r.next.soc;
            ++admissible;
          }
          ++c;
        }
      }
    }
    WriteRaw(dir + "/next.f64", next);
    WriteRaw(dir + "/fuel.f64", fuel);
    WriteRaw(dir + "/ok.u8", ok);

    nlohmann::json out;
    out["problem"] = "paper.toml defaults, UDDS 190-198 s, flexible, step 2 against phi_3";
    out["samples"] = S;
    out["candidates_per_sample"] = G;
    out["admissible"] = admissible;
    const Mlp& net = set.net(k + 1);
    out["layer_sizes"] = net.layer_sizes();
    out["params"] = std::vector<double>(net.params().data(), net.params().data() + net.params().size());
    const MlpNormalization& norm = net.normalization();
    out["input_offset"] = std::vector<double>(norm.input_offset.data(),
                                              norm.input_offset.data() + norm.input_offset.size());
    out["input_scale"] = std::vector<double>(norm.input_scale.data(),
                                             norm.input_scale.data() + norm.input_scale.size());
    out["output_offset"] = norm.output_offset;
    out["output_scale"] = norm.output_scale;
    out["clamp_nonnegative"] = set.clamp_nonnegative();
    if (set.log_scale_g() != 0.0) throw std::runtime_error("the peer has no log-scale targets");

    Eigen::VectorXd targets(X.cols());
    std::vector<Input> u;
    std::vector<TargetStatus> status;
    for (const auto& [name, precision] :
         {std::pair{"double_screened", KernelPrecision::kDoubleScreened},
          std::pair{"float", KernelPrecision::kFloat}}) {
      BellmanKernelOptions o;
      o.precision = precision;
      for (int threads : {1, 2}) {
        double best = 1e300;
        for (int rep = 0; rep < 5; ++rep) {
          const auto t0 = std::chrono::steady_clock::now();
          ComputeBellmanTargetsWith(o, model, reach, Mode::kFlexible, k, X, &set, threads,
                                    targets, &u, &status);
          best = std::min(best, std::chrono::duration<double>(
                                    std::chrono::steady_clock::now() - t0).count());
        }
        const std::string key = std::string(name) + "_" + std::to_string(threads) + "thread" +
                                (threads > 1 ? "s" : "");
        out["powerflex"][key] = {{"seconds", best},
                                 {"cand_per_s", static_cast<double>(S * G) / best}};
        std::cerr << key << ": " << best * 1e3 << " ms, "
                  << static_cast<double>(S * G) / best / 1e6 << " M candidates/s\n";
      }
      if (precision == KernelPrecision::kDoubleScreened) {
        std::vector<double> t(targets.data(), targets.data() + targets.size());
        for (std::size_t i = 0; i < S; ++i) {
          if (status[i] != TargetStatus::kOk) t[i] = -1.0;  // no admissible input
        }
        out["targets"] = t;
      }
    }
    std::ofstream f(dir + "/target_problem.json");
    f << out.dump() << '\n';
    if (!f) throw std::runtime_error(dir + "/target_problem.json: cannot write");
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "powerflex_target_problem: " << e.what() << '\n';
    return 1;
  }
}
