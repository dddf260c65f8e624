// Writes the hand-made seeds of the fuzz corpus: heads of the real files in data/ and
// configs/ in each target's input layout (targets.h), plus small edge cases.
//
//   build/fuzz/fuzz_make_seeds SOURCE_DIR OUT_DIR      (OUT_DIR/<target>/<name>)
//
// Names say what the replay test expects: "ok-*" must load, "bad-*" must be rejected with a
// LoadError. Files the fuzzer adds (--merge) have hash names and may do either.

#include <unistd.h>

#include <Eigen/Core>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/core/mlp.h"
#include "powerflex/fuzz/targets.h"
#include "powerflex/io/model_set_io.h"

namespace fs = std::filesystem;
using powerflex::AdpModelSet;
using powerflex::FitSummary;
using powerflex::Mlp;
using powerflex::MlpNormalization;
using powerflex::Mode;
namespace pf = powerflex::fuzz;
namespace io = powerflex::io;

namespace {

std::string Read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The longest prefix of `text` of whole lines that fits in `max_bytes`.
std::string Head(const std::string& text, std::size_t max_bytes) {
  if (text.size() <= max_bytes) return text;
  const std::size_t nl = text.rfind('\n', max_bytes - 1);
  return text.substr(0, nl == std::string::npos ? max_bytes : nl + 1);
}

class Writer {
 public:
  explicit Writer(fs::path out) : out_(std::move(out)) {}
  void operator()(const std::string& target, const std::string& name, const std::string& data) {
    const pf::Target* t = pf::FindTarget(target);
    if (t == nullptr) throw std::runtime_error("no target " + target);
    fs::create_directories(out_ / target);
    std::ofstream f(out_ / target / name, std::ios::binary);
    f << data;
    if (!f) throw std::runtime_error("cannot write " + (out_ / target / name).string());
    ++count_;
  }
  int count() const { return count_; }

 private:
  fs::path out_;
  int count_ = 0;
};

std::string CycleInput(unsigned char vehicle, unsigned char resample, const std::string& csv) {
  return std::string(1, static_cast<char>(vehicle)) + std::string(1, static_cast<char>(resample)) +
         csv;
}

// A small trained-looking set: Nguyen-Widrow weights, box normalisation, a fit summary.
AdpModelSet MakeSet(Mode mode, int steps, const std::vector<int>& hidden) {
  AdpModelSet set(mode, steps, true, mode == Mode::kFlexible ? 10.0 : 0.0);
  const int inputs = AdpModelSet::Inputs(mode);
  for (int k = 0; k < steps; ++k) {
    Mlp net(inputs, hidden);
    net.InitializeNguyenWidrow(static_cast<std::uint64_t>(100 + k));
    MlpNormalization n;
    n.input_offset = Eigen::VectorXd::Constant(inputs, 0.25);
    n.input_scale = Eigen::VectorXd::Constant(inputs, 1.5);
    n.output_offset = 12.5 + k;
    n.output_scale = 3.0;
    net.set_normalization(n);
    FitSummary f;
    f.iterations = 7 + k;
    f.termination = FitSummary::Termination::kParamChange;
    f.train_rmse = 0.125;
    f.effective_params = 20.5;  // holdout_rmse stays NaN: written as null
    set.Set(k, std::move(net), f);
  }
  return set;
}

std::string SaveSet(const fs::path& dir, const AdpModelSet& set, const std::string& config_digest) {
  const fs::path path = dir / "model_set.json";
  io::SaveModelSetJson(path.string(), set, config_digest, pf::kCycleDigest);
  return Read(path);
}

std::string SaveStep(const fs::path& dir, const AdpModelSet& set, int k) {
  const fs::path path = dir / "phi.json";
  io::SaveModelStepJson(path.string(), set, k, pf::kConfigDigest, pf::kCycleDigest);
  return Read(path);
}

std::string Edit(const std::string& text, const std::function<void(nlohmann::json&)>& edit) {
  nlohmann::json j = nlohmann::json::parse(text);
  edit(j);
  return j.dump() + "\n";
}

void ConfigSeeds(const fs::path& src, Writer& w) {
  const std::string t = "config_toml";
  w(t, "ok-paper.toml", Read(src / "configs/paper.toml"));
  w(t, "ok-test_small.toml", Read(src / "configs/test_small.toml"));
  w(t, "ok-empty.toml", "");
  w(t, "ok-dotted-key.toml", "vehicle.mass_kg = 1300\n");
  w(t, "ok-inline-table.toml", "vehicle = { mass_kg = 1400.5, drag_coeff = 0.31 }\n");
  w(t, "ok-seed-string.toml", "[adp]\nseed = \"18446744073709551615\"\n");
  w(t, "ok-kappa.toml", "[fuel_comp]\nkappa_g_per_unit_soc = 310.0\n");
  w(t, "ok-crlf.toml", "time_step_s = 1\r\n[dp]\r\nsoc_step = 0.001\r\n");
  w(t, "bad-syntax.toml", "[vehicle\nmass_kg = 1\n");
  w(t, "bad-unknown-section.toml", "[vehicles]\nmass_kg = 1\n");
  w(t, "bad-unknown-key.toml", "[vehicle]\nmass = 1350.0\n");
  w(t, "bad-unknown-top-key.toml", "dt = 1.0\n");
  w(t, "bad-wrong-type.toml", "time_step_s = \"1\"\n");
  w(t, "bad-section-is-value.toml", "vehicle = 1\n");
  w(t, "bad-invalid-value.toml", "[vehicle]\nmass_kg = -1.0\n");
  w(t, "bad-nan.toml", "time_step_s = nan\n");
  w(t, "bad-inf.toml", "[bounds]\ndx_m = [-inf, 3.5]\n");
  w(t, "bad-interval-size.toml", "[bounds]\ndx_m = [1.0]\n");
  w(t, "bad-interval-inverted.toml", "[bounds]\ndx_m = [3.5, -3.5]\n");
  w(t, "bad-initial-state.toml", "initial_state = [0, 0]\n");
  w(t, "bad-int-range.toml", "[adp]\nmax_iterations = 9999999999\n");
  w(t, "bad-hidden-float.toml", "[adp]\nhidden_layers = [8.5]\n");
  w(t, "bad-seed-negative.toml", "[adp]\nseed = -1\n");
  w(t, "bad-seed-string.toml", "[adp]\nseed = \"12x\"\n");
  w(t, "bad-seed-overflow.toml", "[adp]\nseed = \"18446744073709551616\"\n");
  w(t, "bad-duplicate-key.toml", "time_step_s = 1\ntime_step_s = 2\n");
  w(t, "bad-date.toml", "time_step_s = 1979-05-27\n");
  w(t, "bad-array-of-tables.toml", "[[vehicle]]\nmass_kg = 1\n");
}

void CycleSeeds(const fs::path& src, Writer& w) {
  const std::string t = "drive_cycle_csv";
  const std::size_t max = pf::FindTarget(t)->max_len - 2;
  const std::string udds = Head(Read(src / "data/cycle_udds.csv"), max);
  const std::string ngsim1 = Head(Read(src / "data/ngsim_i80_platoon_lane1.csv"), max);
  const std::string ngsim3 = Head(Read(src / "data/ngsim_i80_platoon_lane3.csv"), max);
  // Option bytes (CycleOptionsFromBytes): vehicle 0 none, k+1 vehicle k, 8 -> -1, 9 -> 1e6;
  // resample 0 none, 1 -> 1 s, 2 -> 0.1, 3 -> 0.5, 4 -> 0.3, 5 -> 2.5, 6 -> 1e-3, 7 -> 0,
  // 8 -> -1, 9 -> NaN, 10 -> inf, 11 -> 1e-300.
  w(t, "ok-udds-head", CycleInput(0, 0, udds));
  w(t, "ok-hwfet-head", CycleInput(0, 0, Head(Read(src / "data/cycle_hwfet.csv"), max)));
  w(t, "ok-us06-head-resample-0.5", CycleInput(0, 3, Head(Read(src / "data/cycle_us06.csv"), max)));
  w(t, "ok-realworld-head-resample-2.5",
    CycleInput(0, 5, Head(Read(src / "data/realworld_cmap_highway_4108468_1_20070625.csv"), max)));
  w(t, "ok-ngsim1-v0-resample-1", CycleInput(1, 1, ngsim1));
  w(t, "ok-ngsim1-v2-resample-0.3", CycleInput(3, 4, ngsim1));
  w(t, "ok-ngsim3-v4", CycleInput(5, 0, ngsim3));
  w(t, "ok-ngsim3-v1-resample-0.1", CycleInput(2, 2, ngsim3));
  w(t, "ok-crlf-bom-trailing-blank",
    CycleInput(0, 0, "\xEF\xBB\xBFtime_s,speed_mps\r\n0,0\r\n1,1.5\r\n2,3\r\n\r\n \n"));
  w(t, "ok-two-rows-resample-1e-3", CycleInput(0, 6, "time_s,speed_mps\n0,1\n2,3\n"));
  w(t, "ok-exponent-times", CycleInput(0, 1, "time_s,speed_mps\n1e1,0\n1.1e1,2\n1.2e1,4\n"));
  w(t, "bad-ngsim-no-vehicle", CycleInput(0, 1, ngsim1));
  w(t, "bad-ngsim-no-such-vehicle", CycleInput(9, 1, ngsim1));
  w(t, "bad-ngsim-negative-vehicle", CycleInput(8, 1, ngsim1));
  w(t, "bad-plain-with-vehicle", CycleInput(1, 0, udds));
  w(t, "bad-resample-zero", CycleInput(0, 7, udds));
  w(t, "bad-resample-negative", CycleInput(0, 8, udds));
  w(t, "bad-resample-nan", CycleInput(0, 9, udds));
  w(t, "bad-resample-inf", CycleInput(0, 10, udds));
  w(t, "bad-resample-tiny", CycleInput(0, 11, udds));
  w(t, "bad-resample-one-sample", CycleInput(0, 5, "time_s,speed_mps\n0,1\n1,2\n"));
  w(t, "bad-empty", CycleInput(0, 0, ""));
  w(t, "bad-header-only", CycleInput(0, 0, "time_s,speed_mps\n"));
  w(t, "bad-one-row", CycleInput(0, 0, "time_s,speed_mps\n0,1\n"));
  w(t, "bad-no-header", CycleInput(0, 0, "0,1\n1,2\n"));
  w(t, "bad-wrong-header", CycleInput(0, 0, "t,v\n0,1\n1,2\n"));
  w(t, "bad-platoon-header-no-v", CycleInput(1, 0, "time_s,a0_mps2\n0,1\n1,2\n"));
  w(t, "bad-blank-inside", CycleInput(0, 0, "time_s,speed_mps\n0,1\n\n1,2\n"));
  w(t, "bad-non-uniform", CycleInput(0, 0, "time_s,speed_mps\n0,1\n1,2\n2.5,3\n"));
  w(t, "bad-decreasing-time", CycleInput(0, 0, "time_s,speed_mps\n1,1\n0,2\n"));
  w(t, "bad-negative-speed", CycleInput(0, 0, "time_s,speed_mps\n0,1\n1,-2\n"));
  w(t, "bad-nan-speed", CycleInput(0, 0, "time_s,speed_mps\n0,1\n1,nan\n"));
  w(t, "bad-inf-time", CycleInput(0, 0, "time_s,speed_mps\n0,1\ninf,2\n"));
  w(t, "bad-plus-sign", CycleInput(0, 0, "time_s,speed_mps\n0,+1\n1,2\n"));
  w(t, "bad-field-count", CycleInput(0, 0, "time_s,speed_mps\n0,1,2\n1,2\n"));
  w(t, "bad-quoted", CycleInput(0, 0, "time_s,speed_mps\n\"0\",1\n1,2\n"));
}

void EngineSeeds(const fs::path& src, Writer& w) {
  const std::string t = "engine_data_csv";
  const std::string fuel = Read(src / "data/fc_prius_jpn_fuel_map.csv");
  const std::string curve = Read(src / "data/fc_prius_jpn_max_torque.csv");
  const std::string nul(1, '\0');
  const std::string tiny_fuel =
      "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,0.2\n200,10,0.3\n200,20,0.4\n";
  const std::string tiny_curve =
      "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n100,50,-10\n200,60,-10\n";
  w(t, "ok-prius", fuel + nul + curve);
  w(t, "ok-tiny", tiny_fuel + nul + tiny_curve);
  w(t, "bad-no-separator", fuel);
  w(t, "bad-swapped", curve + nul + fuel);
  w(t, "bad-missing-torque",
    "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,0.2\n200,10,0.3\n" + nul + tiny_curve);
  w(t, "bad-extra-torque",
    "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,0.2\n200,10,0.3\n200,20,0.4\n"
    "200,30,0.5\n" +
        nul + tiny_curve);
  w(t, "bad-other-torque",
    "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,0.2\n200,10,0.3\n200,25,0.4\n" + nul +
        tiny_curve);
  w(t, "bad-speed-decreasing",
    "speed_rad_s,torque_Nm,fuel_g_s\n200,10,0.1\n200,20,0.2\n100,10,0.3\n100,20,0.4\n" + nul +
        tiny_curve);
  w(t, "bad-negative-fuel",
    "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,-0.2\n200,10,0.3\n200,20,0.4\n" + nul +
        tiny_curve);
  w(t, "bad-one-speed",
    "speed_rad_s,torque_Nm,fuel_g_s\n100,10,0.1\n100,20,0.2\n" + nul + tiny_curve);
  w(t, "bad-curve-not-covering",
    tiny_fuel + nul +
        "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n100,50,-10\n150,60,-10\n");
  w(t, "bad-curve-zero-torque",
    tiny_fuel + nul +
        "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n100,0,-10\n200,60,-10\n");
  w(t, "bad-curve-decreasing",
    tiny_fuel + nul +
        "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n200,50,-10\n100,60,-10\n");
  w(t, "bad-curve-nan-closed-throttle",
    tiny_fuel + nul +
        "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n100,50,nan\n200,60,-10\n");
  w(t, "bad-curve-one-row",
    tiny_fuel + nul + "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n100,50,-10\n");
}

void ModelSeeds(Writer& w) {
  const fs::path dir =
      fs::temp_directory_path() / ("powerflex-seeds-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const AdpModelSet flex = MakeSet(Mode::kFlexible, 2, {8, 8});
  const AdpModelSet fixed = MakeSet(Mode::kFixed, 1, {});
  const AdpModelSet deep = MakeSet(Mode::kFlexible, 1, {3, 2, 4, 1});
  const std::string flex_json = SaveSet(dir, flex, pf::kConfigDigest);

  std::string t = "model_set_json";
  w(t, "ok-flexible-2-steps.json", flex_json);
  w(t, "ok-fixed-affine.json", SaveSet(dir, fixed, pf::kConfigDigest));
  w(t, "ok-flexible-deep.json", SaveSet(dir, deep, pf::kConfigDigest));
  w(t, "ok-no-model-digest.json",
    Edit(flex_json, [](nlohmann::json& j) { j.erase("model_digest"); }));
  w(t, "ok-no-optional-header.json", Edit(flex_json, [](nlohmann::json& j) {
      j.erase("model_digest");
      j.erase("clamp_nonnegative");
      j.erase("log_scale_g");
    }));
  w(t, "bad-config-digest.json", SaveSet(dir, flex, std::string(64, '0')));
  w(t, "bad-model-digest.json", Edit(flex_json, [](nlohmann::json& j) {
      j["models"][1]["params"][3] = j["models"][1]["params"][3].get<double>() + 1.0;
    }));
  w(t, "bad-params-count.json", Edit(flex_json, [](nlohmann::json& j) {
      j.erase("model_digest");
      j["models"][0]["params"].erase(0);
    }));
  w(t, "bad-steps-mismatch.json", Edit(flex_json, [](nlohmann::json& j) { j["steps"] = 3; }));
  w(t, "bad-step-order.json", Edit(flex_json, [](nlohmann::json& j) {
      j.erase("model_digest");
      std::swap(j["models"][0], j["models"][1]);
    }));
  w(t, "bad-mode.json", Edit(flex_json, [](nlohmann::json& j) { j["mode"] = "fixed"; }));
  w(t, "bad-termination.json", Edit(flex_json, [](nlohmann::json& j) {
      j.erase("model_digest");
      j["models"][0]["fit"]["termination"] = "tired";
    }));
  w(t, "bad-zero-scale.json", Edit(flex_json, [](nlohmann::json& j) {
      j.erase("model_digest");
      j["models"][0]["input_scale"][1] = 0.0;
    }));
  w(t, "bad-not-json.json", "{\"format\": \"powerflex-model-set\",");
  w(t, "bad-not-object.json", "[1, 2, 3]\n");
  w(t, "bad-version.json", Edit(flex_json, [](nlohmann::json& j) { j["version"] = 2; }));

  t = "model_step_json";
  const std::string step_json = SaveStep(dir, flex, 1);
  w(t, "ok-flexible-step-1.json", step_json);
  w(t, "ok-flexible-step-0.json", SaveStep(dir, flex, 0));
  w(t, "ok-fixed-step-0.json", SaveStep(dir, fixed, 0));
  w(t, "bad-step-out-of-range.json",
    Edit(step_json, [](nlohmann::json& j) { j["model"]["step"] = 2; }));
  w(t, "bad-set-format.json",
    Edit(step_json, [](nlohmann::json& j) { j["format"] = "powerflex-model-set"; }));
  w(t, "bad-cycle-digest.json",
    Edit(step_json, [](nlohmann::json& j) { j["cycle_digest"] = std::string(64, 'f'); }));
  w(t, "bad-no-model.json", Edit(step_json, [](nlohmann::json& j) { j.erase("model"); }));
  w(t, "bad-layer-sizes.json", Edit(step_json, [](nlohmann::json& j) {
      j["model"]["layer_sizes"] = {1, 8, 8, 1};
    }));
  w(t, "bad-log-scale.json", Edit(step_json, [](nlohmann::json& j) { j["log_scale_g"] = -1.0; }));
  w(t, "bad-checksum.json", Edit(step_json, [](nlohmann::json& j) {
      j["model"]["params"][0] = j["model"]["params"][0].get<double>() + 1.0;
    }));
  w(t, "bad-no-checksum.json", Edit(step_json, [](nlohmann::json& j) { j.erase("checksum"); }));
  fs::remove_all(dir);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: fuzz_make_seeds SOURCE_DIR OUT_DIR\n";
    return 2;
  }
  try {
    Writer w{fs::path(argv[2])};
    ConfigSeeds(argv[1], w);
    CycleSeeds(argv[1], w);
    EngineSeeds(argv[1], w);
    ModelSeeds(w);
    std::cout << "wrote " << w.count() << " seeds under " << argv[2] << "\n";
  } catch (const std::exception& e) {
    std::cerr << "fuzz_make_seeds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
