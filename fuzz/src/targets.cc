#include "powerflex/fuzz/targets.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <initializer_list>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/engine_data_loader.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/model_set_io.h"

namespace powerflex::fuzz {

const char* const kConfigDigest =
    "b9c89fc2f6a6e858cf339790c83f566fa37886414f483bafdfbc328c8dbb64ad";
const char* const kCycleDigest = "bbfde5ea7e61c072679888db8130a3400b5aa860e22fca1c8b18f0b582a13b7c";

const char* const kConfigSource = "fuzz/config.toml";
const char* const kCycleSource = "fuzz/cycle.csv";
const char* const kFuelMapSource = "fuzz/fuel_map.csv";
const char* const kMaxTorqueSource = "fuzz/max_torque.csv";
const char* const kModelSetSource = "fuzz/model_set.json";
const char* const kModelStepSource = "fuzz/phi_k.json";

namespace {

[[noreturn]] void Violated(const std::string& what) { throw InvariantViolation(what); }

// Two overloads so that checks in loops over samples or parameters build no message unless
// they fail (a string per sample made a 1e7-sample cycle time out).
void Require(bool ok, const char* what) {
  if (!ok) Violated(what);
}
void Require(bool ok, const std::string& what) {
  if (!ok) Violated(what);
}

// Runs `load`; a LoadError becomes kRejected with its message, which must start with one of
// the source names (errors.h: "The message always starts with the file path").
template <typename Load>
Result Run(std::initializer_list<const char*> sources, Load load) {
  try {
    load();
  } catch (const io::LoadError& e) {
    const std::string message = e.what();
    Require(!message.empty(), "LoadError with an empty message");
    const bool named = std::any_of(sources.begin(), sources.end(), [&](const char* source) {
      return message.rfind(source, 0) == 0;
    });
    Require(named, "LoadError message does not start with the source name: " + message);
    return Result{Outcome::kRejected, message};
  }
  return Result{Outcome::kLoaded, ""};
}

bool IsStrictlyIncreasing(const std::vector<double>& v) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) return false;
  }
  return true;
}

bool AllFinite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// The checks common to every loaded network: the documented shape and finite values.
void CheckNet(const Mlp& net, Mode mode, const std::string& where) {
  Require(net.inputs() == AdpModelSet::Inputs(mode), where + ": wrong number of inputs");
  Require(net.layer_sizes().back() == 1, where + ": more than one output");
  const Eigen::VectorXd& p = net.params();
  Require(p.allFinite(), where + ": non-finite parameter");
  const MlpNormalization& n = net.normalization();
  Require(n.input_offset.size() == net.inputs() && n.input_scale.size() == net.inputs(),
          where + ": normalisation of the wrong size");
  Require(n.input_offset.allFinite() && n.input_scale.allFinite() &&
              (n.input_scale.array() != 0.0).all(),
          where + ": bad input normalisation");
  Require(std::isfinite(n.output_offset) && std::isfinite(n.output_scale) && n.output_scale != 0.0,
          where + ": bad output normalisation");
}

// The parameters of a loaded network equal the numbers in the file, read here from the raw
// JSON independently of the loader.
void CheckParamsAgainstJson(const Mlp& net, const nlohmann::json& model, const std::string& where) {
  const nlohmann::json& params = model.at("params");
  Require(params.is_array() && params.size() == static_cast<std::size_t>(net.num_params()),
          where + ": parameter count differs from the file");
  for (std::size_t i = 0; i < params.size(); ++i) {
    if (params[i].get<double>() != net.params()(static_cast<Eigen::Index>(i))) {
      Violated(where + ": params[" + std::to_string(i) + "] differs from the file");
    }
  }
}

// One evaluation at a state inside the default box: exercises the loaded shapes under the
// sanitizers (the value itself may be anything).
void EvaluateOnce(const AdpModelSet& set, int k) {
  Eigen::Matrix3Xd x(3, 1);
  x << 0.0, 0.0, 0.6;
  Eigen::VectorXd y(1);
  set.Evaluate(k, x, y);
}

}  // namespace

io::CycleLoadOptions CycleOptionsFromBytes(unsigned char vehicle_byte,
                                           unsigned char resample_byte) {
  io::CycleLoadOptions options;
  const int v = vehicle_byte % 10;
  if (v >= 1 && v <= 7) options.vehicle = v - 1;
  if (v == 8) options.vehicle = -1;
  if (v == 9) options.vehicle = 1000000;
  static const double kResample[] = {0.0,
                                     1.0,
                                     0.1,
                                     0.5,
                                     0.3,
                                     2.5,
                                     1e-3,
                                     0.0,
                                     -1.0,
                                     std::numeric_limits<double>::quiet_NaN(),
                                     std::numeric_limits<double>::infinity(),
                                     1e-300};
  const int r = resample_byte % 12;
  if (r != 0) options.resample_dt_s = kResample[r];
  return options;
}

Result FuzzConfigToml(std::string_view data) {
  return Run({kConfigSource}, [&] {
    const ProblemConfig config = io::ParseConfigToml(data, kConfigSource);
    std::string error;
    Require(config.IsValid(&error), "loaded config is not valid: " + error);
    // ConfigToToml is documented to read back to exactly the same config.
    const std::string toml = io::ConfigToToml(config);
    ProblemConfig again;
    try {
      again = io::ParseConfigToml(toml, "fuzz/round_trip.toml");
    } catch (const io::LoadError& e) {
      Violated(std::string("ConfigToToml output does not load: ") + e.what() + "\n" + toml);
    }
    Require(io::ConfigToJson(again).dump() == io::ConfigToJson(config).dump(),
            "ConfigToToml round trip changed the config:\n" + toml);
    Require(io::ConfigDigest(again) == io::ConfigDigest(config), "round trip changed the digest");
  });
}

Result FuzzDriveCycleCsv(std::string_view data) {
  const unsigned char b0 = data.size() > 0 ? static_cast<unsigned char>(data[0]) : 0;
  const unsigned char b1 = data.size() > 1 ? static_cast<unsigned char>(data[1]) : 0;
  const io::CycleLoadOptions options = CycleOptionsFromBytes(b0, b1);
  const std::string_view text = data.substr(std::min<std::size_t>(2, data.size()));
  return Run({kCycleSource}, [&] {
    const DriveCycle c = io::ParseDriveCycleCsv(text, kCycleSource, options);
    // drive_cycle.h and cycle_loader.h: >= 2 samples, each finite and >= 0, a positive step.
    Require(c.speed_mps.size() >= 2, "fewer than 2 samples");
    for (double v : c.speed_mps) Require(std::isfinite(v) && v >= 0.0, "bad speed");
    Require(std::isfinite(c.time_step_s) && c.time_step_s > 0.0, "bad time step");
    const std::string expected_name =
        options.vehicle.has_value() ? "cycle#v" + std::to_string(*options.vehicle) : "cycle";
    Require(c.name == expected_name, "name '" + c.name + "', expected '" + expected_name + "'");
    if (!options.resample_dt_s.has_value()) return;

    // Resampling: the step asked for, the first sample kept, every value between the
    // smallest and largest original speed (linear interpolation), and about duration / d + 1
    // samples. The original cycle is the same file loaded without resampling, which must
    // succeed (resampling only adds checks).
    const double d = *options.resample_dt_s;
    Require(c.time_step_s == d, "resampled time step differs from resample_dt_s");
    io::CycleLoadOptions plain = options;
    plain.resample_dt_s.reset();
    DriveCycle base;
    try {
      base = io::ParseDriveCycleCsv(text, kCycleSource, plain);
    } catch (const io::LoadError& e) {
      Violated(std::string("loads resampled but not plain: ") + e.what());
    }
    Require(c.speed_mps.front() == base.speed_mps.front(), "first sample not kept");
    const auto [lo, hi] = std::minmax_element(base.speed_mps.begin(), base.speed_mps.end());
    for (double v : c.speed_mps) {
      Require(v >= *lo && v <= *hi, "resampled speed outside the original range");
    }
    const double n = static_cast<double>(base.speed_mps.size());
    const double count = static_cast<double>(c.speed_mps.size());
    const double duration = (n - 1.0) * base.time_step_s;  // up to the 1e-6 step tolerance
    if (std::isfinite(duration)) {
      Require((count - 1.0) * d <= duration * (1.0 + 1e-5) + 1e-9 * d,
              "resampled cycle longer than the original");
      Require(count * d >= duration * (1.0 - 1e-5), "resampled cycle shorter than the original");
    }
  });
}

Result FuzzEngineDataCsv(std::string_view data) {
  const std::size_t nul = data.find('\0');
  const std::string_view fuel = data.substr(0, nul);
  const std::string_view curve =
      nul == std::string_view::npos ? std::string_view() : data.substr(nul + 1);
  return Run({kFuelMapSource, kMaxTorqueSource}, [&] {
    const EngineMapData m = io::ParseEngineMapData(fuel, kFuelMapSource, curve, kMaxTorqueSource);
    // engine_data_loader.h / engine_map.h: a full rectangular grid on strictly increasing
    // axes, finite non-negative fuel, a strictly increasing full-load curve with torques > 0.
    Require(m.speed_rad_s.size() >= 2 && m.torque_Nm.size() >= 2, "grid smaller than 2 x 2");
    Require(m.fuel_g_s.size() == m.speed_rad_s.size() * m.torque_Nm.size(),
            "fuel grid not speeds x torques");
    Require(IsStrictlyIncreasing(m.speed_rad_s) && IsStrictlyIncreasing(m.torque_Nm),
            "grid axes not strictly increasing");
    Require(AllFinite(m.speed_rad_s) && AllFinite(m.torque_Nm) && AllFinite(m.fuel_g_s),
            "non-finite grid value");
    for (double f : m.fuel_g_s) Require(f >= 0.0, "negative fuel rate");
    Require(m.full_load_speed_rad_s.size() >= 2 &&
                m.full_load_speed_rad_s.size() == m.full_load_torque_Nm.size(),
            "bad full-load curve size");
    Require(IsStrictlyIncreasing(m.full_load_speed_rad_s), "full-load speeds not increasing");
    Require(AllFinite(m.full_load_speed_rad_s) && AllFinite(m.full_load_torque_Nm),
            "non-finite full-load value");
    for (double t : m.full_load_torque_Nm) Require(t > 0.0, "full-load torque <= 0");
    try {
      m.Validate();
    } catch (const std::invalid_argument& e) {
      Violated(std::string("loaded data fails Validate: ") + e.what());
    }
  });
}

Result FuzzModelSetJson(std::string_view data) {
  return Run({kModelSetSource}, [&] {
    const AdpModelSet set =
        io::ParseModelSetJson(data, kModelSetSource, kConfigDigest, kCycleDigest);
    // The loader accepted it, so it is valid JSON with these fields; compare with the raw file.
    const nlohmann::json j = nlohmann::json::parse(data.begin(), data.end());
    Require(set.steps() >= 1 && set.steps() == j.at("steps").get<int>(), "wrong number of steps");
    // An exact tail is declared by the file (its values are the reader's to attach): every
    // network before it must be there.
    const int tail = j.contains("exact_tail_steps") ? j.at("exact_tail_steps").get<int>() : 0;
    Require(set.tail_start() == set.steps() - tail, "wrong exact tail");
    Require(set.Complete() == (tail == 0), "incomplete model set");
    Require(ToString(set.mode()) == j.at("mode").get<std::string>(), "wrong mode");
    for (int k = 0; k < set.tail_start(); ++k) {
      const std::string where = "models[" + std::to_string(k) + "]";
      CheckNet(set.net(k), set.mode(), where);
      CheckParamsAgainstJson(set.net(k), j.at("models").at(static_cast<std::size_t>(k)), where);
    }
    if (j.contains("model_digest") && j.at("model_digest").is_string()) {
      Require(j.at("model_digest").get<std::string>() == io::ModelSetDigest(set),
              "model_digest accepted but different");
    }
    if (set.tail_start() > 0) {
      EvaluateOnce(set, 0);
      EvaluateOnce(set, set.tail_start() - 1);
    }
  });
}

Result FuzzModelStepJson(std::string_view data) {
  return Run({kModelStepSource}, [&] {
    const io::ModelStepFile f =
        io::ParseModelStepJson(data, kModelStepSource, kConfigDigest, kCycleDigest);
    const nlohmann::json j = nlohmann::json::parse(data.begin(), data.end());
    Require(f.steps >= 1 && f.steps == j.at("steps").get<int>(), "wrong number of steps");
    Require(f.step >= 0 && f.step < f.steps, "step outside [0, steps)");
    Require(f.step == j.at("model").at("step").get<int>(), "wrong step");
    CheckNet(f.net, f.mode, "model");
    CheckParamsAgainstJson(f.net, j.at("model"), "model");
    // One evaluation, as in EvaluateOnce (not through an AdpModelSet of f.steps steps: the
    // header may declare up to 1e7 of them).
    Eigen::VectorXd x = Eigen::VectorXd::Constant(f.net.inputs(), 0.6);
    f.net.Evaluate(x);
  });
}

const std::vector<Target>& Targets() {
  static const std::vector<Target> kTargets = {
      {"config_toml", &FuzzConfigToml, 8192},        {"drive_cycle_csv", &FuzzDriveCycleCsv, 4096},
      {"engine_data_csv", &FuzzEngineDataCsv, 8192}, {"model_set_json", &FuzzModelSetJson, 16384},
      {"model_step_json", &FuzzModelStepJson, 8192},
  };
  return kTargets;
}

const Target* FindTarget(std::string_view name) {
  for (const Target& t : Targets()) {
    if (name == t.name) return &t;
  }
  return nullptr;
}

}  // namespace powerflex::fuzz
