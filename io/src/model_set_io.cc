#include "powerflex/io/model_set_io.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <cerrno>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>


#include <nlohmann/json.hpp>

#include "powerflex/io/atomic_file.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

constexpr const char* kFormat = "powerflex-model-set";

// The whole file, byte for byte; LoadError naming the path when it cannot be read.
std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw LoadError(path + ": cannot open");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw LoadError(path + ": read error");
  return text;
}
constexpr int kVersion = 1;

FitSummary::Termination TerminationFromString(const std::string& s, const std::string& where) {
  FitSummary::Termination t;
  if (powerflex::TerminationFromString(s, &t)) return t;
  throw LoadError(where + ": unknown termination '" + s + "'");
}

std::vector<double> DoubleArray(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array()) throw LoadError(where + ": expected an array of numbers");
  std::vector<double> v;
  v.reserve(j.size());
  for (const auto& x : j) {
    if (!x.is_number()) throw LoadError(where + ": expected numbers only");
    const double d = x.get<double>();
    if (!std::isfinite(d)) throw LoadError(where + ": non-finite value");
    v.push_back(d);
  }
  return v;
}

nlohmann::json ModelToJson(const AdpModelSet& set, int k) {
  const Mlp& net = set.net(k);
  const MlpNormalization& n = net.normalization();
  nlohmann::json m;
  m["step"] = k;
  m["layer_sizes"] = net.layer_sizes();
  m["params"] = std::vector<double>(net.params().data(), net.params().data() + net.num_params());
  Eigen::VectorXd off = n.input_offset.size() ? n.input_offset : Eigen::VectorXd::Zero(net.inputs());
  Eigen::VectorXd sc = n.input_scale.size() ? n.input_scale : Eigen::VectorXd::Ones(net.inputs());
  m["input_offset"] = std::vector<double>(off.data(), off.data() + off.size());
  m["input_scale"] = std::vector<double>(sc.data(), sc.data() + sc.size());
  m["output_offset"] = n.output_offset;
  m["output_scale"] = n.output_scale;
  const FitSummary& f = set.fit(k);
  nlohmann::json fit;
  fit["iterations"] = f.iterations;
  fit["termination"] = ToString(f.termination);
  fit["train_rmse"] = std::isfinite(f.train_rmse) ? nlohmann::json(f.train_rmse) : nlohmann::json();
  fit["holdout_rmse"] =
      std::isfinite(f.holdout_rmse) ? nlohmann::json(f.holdout_rmse) : nlohmann::json();
  fit["effective_params"] =
      std::isfinite(f.effective_params) ? nlohmann::json(f.effective_params) : nlohmann::json();
  m["fit"] = fit;
  return m;
}

// The fields a model set file and a model step file share.
nlohmann::json Header(const char* format, const AdpModelSet& set, const std::string& config_digest,
                      const std::string& cycle_digest) {
  nlohmann::json j;
  j["format"] = format;
  j["version"] = kVersion;
  j["mode"] = ToString(set.mode());
  j["steps"] = set.steps();
  j["clamp_nonnegative"] = set.clamp_nonnegative();
  j["log_scale_g"] = set.log_scale_g();
  if (set.tail_start() < set.steps()) j["exact_tail_steps"] = set.steps() - set.tail_start();
  j["config_digest"] = config_digest;
  j["cycle_digest"] = cycle_digest;
  return j;
}

}  // namespace

void SaveModelStepJson(const std::string& path, const AdpModelSet& set, int k,
                       const std::string& config_digest, const std::string& cycle_digest) {
  if (!set.Has(k)) throw std::runtime_error(path + ": step " + std::to_string(k) + " is not trained");
  nlohmann::json j = Header("powerflex-model-step", set, config_digest, cycle_digest);
  j["model"] = ModelToJson(set, k);
  j["checksum"] = StepChecksum(set, k);
  WriteFileAtomically(path, j.dump() + "\n", Durability::kDurable);
}

namespace {

// What both hashes below cover of the set's options: mode, horizon and target transform.
void HashSetOptions(Mode mode, int steps, bool clamp_nonnegative, double log_scale_g, Sha256* h) {
  h->Update(std::string_view(ToString(mode)));
  h->Update(static_cast<std::int64_t>(steps));
  h->Update(static_cast<std::int64_t>(clamp_nonnegative ? 1 : 0));
  h->Update(log_scale_g);
}

void HashSetOptions(const AdpModelSet& set, Sha256* h) {
  HashSetOptions(set.mode(), set.steps(), set.clamp_nonnegative(), set.log_scale_g(), h);
}

// One network: layer sizes, parameters (preceded by their count when count_params, as the model
// digest has always done; step checksums never did) and normalisation.
void HashNet(const Mlp& net, bool count_params, Sha256* h) {
  h->Update(static_cast<std::int64_t>(net.layer_sizes().size()));
  for (int s : net.layer_sizes()) h->Update(static_cast<std::int64_t>(s));
  const Eigen::VectorXd& p = net.params();
  if (count_params) h->Update(static_cast<std::int64_t>(p.size()));
  for (Eigen::Index i = 0; i < p.size(); ++i) h->Update(p(i));
  const MlpNormalization& n = net.normalization();
  for (Eigen::Index i = 0; i < net.inputs(); ++i) {
    h->Update(n.input_offset.size() > i ? n.input_offset(i) : 0.0);
    h->Update(n.input_scale.size() > i ? n.input_scale(i) : 1.0);
  }
  h->Update(n.output_offset);
  h->Update(n.output_scale);
}

// StepChecksum of step k of a set with these options, from its network and fit alone (a step
// file is checked without allocating the horizon it names).
std::string StepChecksumOf(Mode mode, int steps, bool clamp_nonnegative, double log_scale_g,
                           int k, const Mlp& net, const FitSummary& f) {
  Sha256 h;
  h.Update(std::string_view("powerflex-model-step"));
  HashSetOptions(mode, steps, clamp_nonnegative, log_scale_g, &h);
  h.Update(static_cast<std::int64_t>(k));
  HashNet(net, /*count_params=*/false, &h);
  h.Update(static_cast<std::int64_t>(f.iterations));
  h.Update(std::string_view(ToString(f.termination)));
  h.Update(f.train_rmse);
  h.Update(f.holdout_rmse);
  h.Update(f.effective_params);
  return h.HexDigest();
}

}  // namespace

std::string ModelSetDigest(const AdpModelSet& set) {
  Sha256 h;
  HashSetOptions(set, &h);
  for (int k = 0; k < set.steps(); ++k) {
    h.Update(static_cast<std::int64_t>(k));
    if (!set.Has(k)) {
      h.Update(static_cast<std::int64_t>(-1));
      continue;
    }
    HashNet(set.net(k), /*count_params=*/true, &h);
  }
  if (set.tail_start() < set.steps()) {
    // The tail's values are a function of the config (its digest covers them); only where
    // it starts is the set's own.
    h.Update(std::string_view("exact_tail"));
    h.Update(static_cast<std::int64_t>(set.tail_start()));
  }
  return h.HexDigest();
}

void SaveModelSetJson(const std::string& path, const AdpModelSet& set,
                      const std::string& config_digest, const std::string& cycle_digest) {
  if (!set.Complete()) throw std::runtime_error(path + ": model set is incomplete");
  nlohmann::json j = Header(kFormat, set, config_digest, cycle_digest);
  j["model_digest"] = ModelSetDigest(set);
  nlohmann::json models = nlohmann::json::array();
  for (int k = 0; k < set.tail_start(); ++k) models.push_back(ModelToJson(set, k));
  j["models"] = std::move(models);
  WriteFileAtomically(path, j.dump() + "\n", Durability::kDurable);
}

namespace {

// Typed reads of the members of one JSON object; every failure is a LoadError that names
// `where` (the path, and the entry inside the file) and the field.
class Fields {
 public:
  Fields(const nlohmann::json& object, std::string where)
      : object_(object), where_(std::move(where)) {
    if (!object_.is_object()) throw LoadError(where_ + ": expected a JSON object");
  }

  const std::string& where() const { return where_; }
  bool Has(const char* key) const { return object_.contains(key); }

  const nlohmann::json& Need(const char* key) const {
    const auto it = object_.find(key);
    if (it == object_.end()) throw LoadError(where_ + ": missing field '" + key + "'");
    return *it;
  }
  std::string String(const char* key) const {
    const nlohmann::json& v = Need(key);
    if (!v.is_string()) throw LoadError(where_ + ": field '" + key + "' must be a string");
    return v.get<std::string>();
  }
  bool Bool(const char* key) const {
    const nlohmann::json& v = Need(key);
    if (!v.is_boolean()) throw LoadError(where_ + ": field '" + key + "' must be true or false");
    return v.get<bool>();
  }
  // An integer (JSON number without fraction or exponent) in [lo, hi].
  std::int64_t Integer(const char* key, std::int64_t lo, std::int64_t hi) const {
    return IntegerIn(Need(key), where_ + ": field '" + key + "'", lo, hi);
  }
  double Finite(const char* key) const {
    const nlohmann::json& v = Need(key);
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      throw LoadError(where_ + ": field '" + key + "' must be a finite number");
    }
    return v.get<double>();
  }
  // A number, or null for "not available" (NaN).
  double NumberOrNull(const char* key) const {
    const nlohmann::json& v = Need(key);
    if (v.is_null()) return std::numeric_limits<double>::quiet_NaN();
    if (!v.is_number()) throw LoadError(where_ + ": field '" + key + "' must be a number or null");
    return v.get<double>();
  }

  static std::int64_t IntegerIn(const nlohmann::json& v, const std::string& what,
                                std::int64_t lo, std::int64_t hi) {
    const std::string range =
        "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    // nlohmann stores every non-negative integer as unsigned: compare as unsigned only when it
    // does not fit the signed range (then it is above any hi).
    constexpr auto kInt64Max = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
    if (v.is_number_unsigned() && v.get<std::uint64_t>() > kInt64Max) {
      throw LoadError(what + " must be " + range);
    }
    if (!v.is_number_integer() || v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi) {
      throw LoadError(what + " must be " + range);
    }
    return v.get<std::int64_t>();
  }

 private:
  const nlohmann::json& object_;
  std::string where_;
};

// Bounds of what a file may ask us to allocate: a network of at most kMaxLayerSize units per
// layer, and never more parameters than the file actually holds (checked before the network is
// built, so a short file cannot make us allocate a huge one).
constexpr int kMaxLayerSize = 4096;
constexpr std::int64_t kMaxSteps = 10000000;

struct SetHeader {
  Mode mode = Mode::kFlexible;
  int steps = 0;
  bool clamp_nonnegative = true;
  double log_scale_g = 0.0;
  int exact_tail_steps = 0;  ///< model sets only
};

nlohmann::json ParseJson(std::string_view text, const std::string& path) {
  try {
    return nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::exception& e) {
    throw LoadError(path + ": not valid JSON: " + e.what());
  }
}

// The fields a model set file and a model step file share, checked against the expected
// format and digests.
SetHeader ReadHeader(const Fields& f, const char* format, const char* what,
                     const std::string& expected_config_digest,
                     const std::string& expected_cycle_digest) {
  const std::string& path = f.where();
  if (!f.Has("format") || !f.Need("format").is_string() || f.String("format") != format) {
    throw LoadError(path + ": not a powerflex " + what + " (field 'format')");
  }
  if (!f.Need("version").is_number_integer() || f.Need("version") != kVersion) {
    throw LoadError(path + ": unsupported " + what + " version (expected " +
                    std::to_string(kVersion) + ")");
  }
  const std::string cfg = f.String("config_digest");
  if (cfg != expected_config_digest) {
    throw LoadError(path + ": trained for another config (config_digest " + cfg +
                    ", this config is " + expected_config_digest + ")");
  }
  const std::string cyc = f.String("cycle_digest");
  if (cyc != expected_cycle_digest) {
    throw LoadError(path + ": trained for another drive cycle (cycle_digest " + cyc +
                    ", this cycle is " + expected_cycle_digest + ")");
  }
  SetHeader h;
  const std::string mode_s = f.String("mode");
  if (mode_s != "fixed" && mode_s != "flexible") {
    throw LoadError(path + ": field 'mode' must be fixed or flexible, got '" + mode_s + "'");
  }
  h.mode = mode_s == "fixed" ? Mode::kFixed : Mode::kFlexible;
  h.steps = static_cast<int>(f.Integer("steps", 1, kMaxSteps));
  if (f.Has("clamp_nonnegative")) h.clamp_nonnegative = f.Bool("clamp_nonnegative");
  if (f.Has("log_scale_g")) {
    const nlohmann::json& v = f.Need("log_scale_g");
    if (!v.is_number() || !std::isfinite(v.get<double>()) || !(v.get<double>() >= 0.0)) {
      throw LoadError(path + ": field 'log_scale_g' must be a finite number >= 0");
    }
    h.log_scale_g = v.get<double>();
  }
  if (f.Has("exact_tail_steps")) {
    h.exact_tail_steps = static_cast<int>(f.Integer("exact_tail_steps", 0, h.steps));
  }
  return h;
}

struct StepModel {
  int step = 0;
  Mlp net{1, {}};
  FitSummary fit;
};

// One entry of "models" (or the "model" of a step file). `step` is the step it must have, or
// -1 for any step in [0, steps).
StepModel ReadModel(const nlohmann::json& json, const std::string& where, const SetHeader& h,
                    int step) {
  const Fields m(json, where);
  StepModel out;
  if (step >= 0) {
    if (m.Integer("step", 0, h.steps - 1) != step) {
      throw LoadError(where + ": field 'step' must be " + std::to_string(step));
    }
    out.step = step;
  } else {
    out.step = static_cast<int>(m.Integer("step", 0, h.steps - 1));
  }

  const nlohmann::json& sizes_json = m.Need("layer_sizes");
  const int inputs = AdpModelSet::Inputs(h.mode);
  const std::string sizes_expected =
      ": layer_sizes must be [" + std::to_string(inputs) + ", ..., 1]";
  if (!sizes_json.is_array() || sizes_json.size() < 2) throw LoadError(where + sizes_expected);
  std::vector<int> sizes;
  sizes.reserve(sizes_json.size());
  for (std::size_t i = 0; i < sizes_json.size(); ++i) {
    sizes.push_back(static_cast<int>(Fields::IntegerIn(
        sizes_json[i], where + ": layer_sizes[" + std::to_string(i) + "]", 1, kMaxLayerSize)));
  }
  if (sizes.front() != inputs || sizes.back() != 1) throw LoadError(where + sizes_expected);

  const std::vector<double> p = DoubleArray(m.Need("params"), where + ".params");
  // Mlp's count, sum of out * (in + 1), compared before the network is allocated. Each term is
  // at most 4096 * 4097 and there are fewer terms than bytes in the file: no overflow.
  std::int64_t num_params = 0;
  for (std::size_t l = 0; l + 1 < sizes.size(); ++l) {
    num_params += static_cast<std::int64_t>(sizes[l + 1]) * (sizes[l] + 1);
  }
  if (num_params != static_cast<std::int64_t>(p.size())) {
    throw LoadError(where + ": params has " + std::to_string(p.size()) +
                    " values, layer_sizes need " + std::to_string(num_params));
  }
  out.net = Mlp(inputs, std::vector<int>(sizes.begin() + 1, sizes.end() - 1));
  out.net.SetParams(
      Eigen::Map<const Eigen::VectorXd>(p.data(), static_cast<Eigen::Index>(p.size())));

  const std::vector<double> off = DoubleArray(m.Need("input_offset"), where + ".input_offset");
  const std::vector<double> sc = DoubleArray(m.Need("input_scale"), where + ".input_scale");
  if (static_cast<int>(off.size()) != inputs || static_cast<int>(sc.size()) != inputs) {
    throw LoadError(where + ": input_offset/input_scale must have " + std::to_string(inputs) +
                    " values");
  }
  for (double s : sc) {
    if (!(s != 0.0)) throw LoadError(where + ": input_scale must be non-zero");
  }
  MlpNormalization n;
  n.input_offset = Eigen::Map<const Eigen::VectorXd>(off.data(), inputs);
  n.input_scale = Eigen::Map<const Eigen::VectorXd>(sc.data(), inputs);
  n.output_offset = m.Finite("output_offset");
  n.output_scale = m.Finite("output_scale");
  if (n.output_scale == 0.0) throw LoadError(where + ": field 'output_scale' must be non-zero");
  out.net.set_normalization(n);

  const Fields fit(m.Need("fit"), where + ".fit");
  out.fit.iterations =
      static_cast<int>(fit.Integer("iterations", 0, std::numeric_limits<int>::max()));
  out.fit.termination = TerminationFromString(fit.String("termination"), where);
  out.fit.train_rmse = fit.NumberOrNull("train_rmse");
  out.fit.holdout_rmse = fit.NumberOrNull("holdout_rmse");
  out.fit.effective_params = fit.NumberOrNull("effective_params");
  return out;
}

// Runs `load`; a JSON access error or a rejected network that slipped past the checks above
// still becomes a LoadError naming the source.
template <typename Load>
auto AsLoadError(const std::string& path, Load load) -> decltype(load()) {
  try {
    return load();
  } catch (const nlohmann::json::exception& e) {
    throw LoadError(path + ": " + e.what());
  } catch (const std::invalid_argument& e) {
    throw LoadError(path + ": " + e.what());
  }
}

}  // namespace

AdpModelSet ParseModelSetJson(std::string_view text, const std::string& path,
                              const std::string& expected_config_digest,
                              const std::string& expected_cycle_digest) {
  return AsLoadError(path, [&] {
    const nlohmann::json j = ParseJson(text, path);
    const Fields f(j, path);
    const SetHeader h =
        ReadHeader(f, kFormat, "model set", expected_config_digest, expected_cycle_digest);
    const nlohmann::json& models = f.Need("models");
    const int networks = h.steps - h.exact_tail_steps;
    if (!models.is_array() || models.size() != static_cast<std::size_t>(networks)) {
      throw LoadError(path + ": field 'models' must hold " + std::to_string(networks) +
                      " entries");
    }
    AdpModelSet set(h.mode, h.steps, h.clamp_nonnegative, h.log_scale_g);
    set.DeclareExactTail(networks);
    for (int k = 0; k < networks; ++k) {
      StepModel m = ReadModel(models[static_cast<std::size_t>(k)],
                              path + ": models[" + std::to_string(k) + "]", h, k);
      set.Set(k, std::move(m.net), m.fit);
    }
    if (f.Has("model_digest") && f.Need("model_digest").is_string() &&
        f.String("model_digest") != ModelSetDigest(set)) {
      throw LoadError(path + ": model_digest does not match the stored models (corrupted file)");
    }
    return set;
  });
}

AdpModelSet LoadModelSetJson(const std::string& path, const std::string& expected_config_digest,
                             const std::string& expected_cycle_digest) {
  return ParseModelSetJson(ReadText(path), path, expected_config_digest, expected_cycle_digest);
}

ModelStepFile ParseModelStepJson(std::string_view text, const std::string& path,
                                 const std::string& expected_config_digest,
                                 const std::string& expected_cycle_digest) {
  return AsLoadError(path, [&] {
    const nlohmann::json j = ParseJson(text, path);
    const Fields f(j, path);
    const SetHeader h = ReadHeader(f, "powerflex-model-step", "model step", expected_config_digest,
                                   expected_cycle_digest);
    StepModel m = ReadModel(f.Need("model"), path + ": model", h, -1);
    ModelStepFile out;
    out.mode = h.mode;
    out.steps = h.steps;
    out.clamp_nonnegative = h.clamp_nonnegative;
    out.log_scale_g = h.log_scale_g;
    out.step = m.step;
    out.net = std::move(m.net);
    out.fit = m.fit;
    // The checksum over what was read: a torn write cannot get here (not valid JSON), a
    // changed digit or field can, and is refused.
    const nlohmann::json& stored = f.Need("checksum");
    if (!stored.is_string()) throw LoadError(path + ": field 'checksum' must be a string");
    const std::string actual = StepChecksumOf(out.mode, out.steps, out.clamp_nonnegative,
                                              out.log_scale_g, out.step, out.net, out.fit);
    if (stored.get<std::string>() != actual) {
      throw LoadError(path + ": checksum mismatch (stored " + stored.get<std::string>() +
                      ", contents give " + actual + "): corrupted checkpoint");
    }
    return out;
  });
}

ModelStepFile LoadModelStepJson(const std::string& path, const std::string& expected_config_digest,
                                const std::string& expected_cycle_digest) {
  return ParseModelStepJson(ReadText(path), path, expected_config_digest, expected_cycle_digest);
}


std::string StepChecksum(const AdpModelSet& set, int k) {
  if (!set.Has(k)) throw std::invalid_argument("StepChecksum: step " + std::to_string(k) + " is not trained");
  return StepChecksumOf(set.mode(), set.steps(), set.clamp_nonnegative(), set.log_scale_g(), k,
                        set.net(k), set.fit(k));
}

void LoadModelStepJson(const std::string& path, const std::string& expected_config_digest,
                       const std::string& expected_cycle_digest, int k, AdpModelSet* set) {
  if (set == nullptr) throw std::invalid_argument("LoadModelStepJson: null set");
  const ModelStepFile f = LoadModelStepJson(path, expected_config_digest, expected_cycle_digest);
  if (f.mode != set->mode() || f.steps != set->steps() ||
      f.clamp_nonnegative != set->clamp_nonnegative() || f.log_scale_g != set->log_scale_g()) {
    throw LoadError(path + ": belongs to another job (mode, steps or target options differ)");
  }
  if (f.step != k) {
    throw LoadError(path + ": holds step " + std::to_string(f.step) + ", expected step " +
                    std::to_string(k));
  }
  set->Set(k, f.net, f.fit);
}

}  // namespace powerflex::io
