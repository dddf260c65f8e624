#include "powerflex/io/model_set_io.h"

#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <fcntl.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "powerflex/io/digest.h"
#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

constexpr const char* kFormat = "powerflex-model-set";
constexpr int kVersion = 1;

FitSummary::Termination TerminationFromString(const std::string& s, const std::string& where) {
  using T = FitSummary::Termination;
  for (T t : {T::kParamChange, T::kMaxIterations, T::kMuLimit, T::kGradient}) {
    if (s == ToString(t)) return t;
  }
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
  j["config_digest"] = config_digest;
  j["cycle_digest"] = cycle_digest;
  return j;
}

// Temp file, fsync, rename, fsync of the directory: a reader never sees a torn file, and after
// a crash (even of the machine) the file is either the old one or the new one, complete.
void WriteAtomically(const std::string& path, const nlohmann::json& j) {
  const std::string tmp = path + ".tmp";
  const std::string text = j.dump() + "\n";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(tmp + ": cannot open for writing: " + std::strerror(errno));
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t w = ::write(fd, text.data() + done, text.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      throw std::runtime_error(tmp + ": write failed: " + why);
    }
    done += static_cast<std::size_t>(w);
  }
  if (::fsync(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    throw std::runtime_error(tmp + ": fsync failed: " + why);
  }
  ::close(fd);
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    throw std::runtime_error(path + ": cannot rename " + tmp + " into place");
  }
  const std::string dir = std::filesystem::path(path).parent_path().string();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);  // best effort: the rename is durable once the directory is
    ::close(dfd);
  }
}

nlohmann::json ParseJsonFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw LoadError(path + ": cannot open");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw LoadError(path + ": not valid JSON: " + e.what());
  }
}

// The header fields a model set and a model step share: format, version, digests, mode,
// steps and the target options.
struct ParsedHeader {
  Mode mode = Mode::kFlexible;
  int steps = 0;
  bool clamp = true;
  double log_scale = 0.0;
};

ParsedHeader ParseHeader(const nlohmann::json& j, const std::string& path, const char* format,
                         const std::string& expected_config_digest,
                         const std::string& expected_cycle_digest) {
  auto need = [&](const char* key) -> const nlohmann::json& {
    if (!j.is_object() || !j.contains(key)) throw LoadError(path + ": missing field '" + key + "'");
    return j.at(key);
  };
  auto need_string = [&](const char* key) {
    const nlohmann::json& v = need(key);
    if (!v.is_string()) throw LoadError(path + ": field '" + key + "' must be a string");
    return v.get<std::string>();
  };
  if (!need("format").is_string() || need("format").get<std::string>() != format) {
    throw LoadError(path + ": not a " + format + " file (field 'format')");
  }
  if (!need("version").is_number_integer() || need("version").get<long long>() != kVersion) {
    throw LoadError(path + ": unsupported version (expected " + std::to_string(kVersion) + ")");
  }
  const std::string cfg = need_string("config_digest");
  if (cfg != expected_config_digest) {
    throw LoadError(path + ": trained for another config (config_digest " + cfg +
                    ", this config is " + expected_config_digest + ")");
  }
  const std::string cyc = need_string("cycle_digest");
  if (cyc != expected_cycle_digest) {
    throw LoadError(path + ": trained for another drive cycle (cycle_digest " + cyc +
                    ", this cycle is " + expected_cycle_digest + ")");
  }
  ParsedHeader h;
  const std::string mode_s = need_string("mode");
  if (mode_s != "fixed" && mode_s != "flexible") {
    throw LoadError(path + ": field 'mode' must be fixed or flexible, got '" + mode_s + "'");
  }
  h.mode = mode_s == "fixed" ? Mode::kFixed : Mode::kFlexible;
  if (!need("steps").is_number_integer() || need("steps").get<long long>() < 1 ||
      need("steps").get<long long>() > 10000000) {
    throw LoadError(path + ": field 'steps' must be an integer in [1, 10000000]");
  }
  h.steps = need("steps").get<int>();
  if (j.contains("clamp_nonnegative")) {
    if (!j.at("clamp_nonnegative").is_boolean()) {
      throw LoadError(path + ": field 'clamp_nonnegative' must be true or false");
    }
    h.clamp = j.at("clamp_nonnegative").get<bool>();
  }
  if (j.contains("log_scale_g")) {
    if (!j.at("log_scale_g").is_number() || !(j.at("log_scale_g").get<double>() >= 0.0)) {
      throw LoadError(path + ": field 'log_scale_g' must be a number >= 0");
    }
    h.log_scale = j.at("log_scale_g").get<double>();
  }
  return h;
}

// One "models" entry back into a network and its fit summary; `where` names it in errors.
void ModelFromJson(const nlohmann::json& m, Mode mode, int k, const std::string& where,
                   AdpModelSet* set) {
  try {
    if (!m.is_object()) throw LoadError(where + ": expected an object");
    if (m.at("step").get<int>() != k) throw LoadError(where + ": field 'step' must be " + std::to_string(k));
    const std::vector<int> sizes = m.at("layer_sizes").get<std::vector<int>>();
    if (sizes.size() < 2 || sizes.size() > 10 || sizes.front() != AdpModelSet::Inputs(mode) ||
        sizes.back() != 1) {
      throw LoadError(where + ": layer_sizes must be [" +
                      std::to_string(AdpModelSet::Inputs(mode)) + ", ..., 1] with at most 8 hidden layers");
    }
    for (int s : sizes) {
      if (s < 1 || s > 4096) throw LoadError(where + ": layer size out of range [1, 4096]");
    }
    Mlp net(sizes.front(), std::vector<int>(sizes.begin() + 1, sizes.end() - 1));
    const std::vector<double> p = DoubleArray(m.at("params"), where + ".params");
    if (static_cast<Eigen::Index>(p.size()) != net.num_params()) {
      throw LoadError(where + ": params has " + std::to_string(p.size()) + " values, layer_sizes need " +
                      std::to_string(net.num_params()));
    }
    net.SetParams(Eigen::Map<const Eigen::VectorXd>(p.data(), static_cast<Eigen::Index>(p.size())));
    MlpNormalization n;
    const std::vector<double> off = DoubleArray(m.at("input_offset"), where + ".input_offset");
    const std::vector<double> sc = DoubleArray(m.at("input_scale"), where + ".input_scale");
    if (static_cast<int>(off.size()) != net.inputs() || static_cast<int>(sc.size()) != net.inputs()) {
      throw LoadError(where + ": input_offset/input_scale must have " + std::to_string(net.inputs()) + " values");
    }
    n.input_offset = Eigen::Map<const Eigen::VectorXd>(off.data(), net.inputs());
    n.input_scale = Eigen::Map<const Eigen::VectorXd>(sc.data(), net.inputs());
    n.output_offset = m.at("output_offset").get<double>();
    n.output_scale = m.at("output_scale").get<double>();
    for (double s : sc) {
      if (!(s != 0.0)) throw LoadError(where + ": input_scale must be non-zero");
    }
    if (!std::isfinite(n.output_offset) || !std::isfinite(n.output_scale) || n.output_scale == 0.0) {
      throw LoadError(where + ": output_offset/output_scale must be finite, scale non-zero");
    }
    net.set_normalization(n);
    FitSummary f;
    const nlohmann::json& fit = m.at("fit");
    f.iterations = fit.at("iterations").get<int>();
    f.termination = TerminationFromString(fit.at("termination").get<std::string>(), where);
    auto opt = [&](const char* key) {
      return fit.at(key).is_null() ? std::numeric_limits<double>::quiet_NaN() : fit.at(key).get<double>();
    };
    f.train_rmse = opt("train_rmse");
    f.holdout_rmse = opt("holdout_rmse");
    f.effective_params = opt("effective_params");
    set->Set(k, std::move(net), f);
  } catch (const nlohmann::json::exception& e) {
    throw LoadError(where + ": " + e.what());
  }
}

}  // namespace

void SaveModelStepJson(const std::string& path, const AdpModelSet& set, int k,
                       const std::string& config_digest, const std::string& cycle_digest) {
  if (!set.Has(k)) throw std::runtime_error(path + ": step " + std::to_string(k) + " is not trained");
  nlohmann::json j = Header("powerflex-model-step", set, config_digest, cycle_digest);
  j["model"] = ModelToJson(set, k);
  j["checksum"] = StepChecksum(set, k);
  WriteAtomically(path, j);
}

std::string ModelSetDigest(const AdpModelSet& set) {
  Sha256 h;
  h.Update(std::string_view(ToString(set.mode())));
  h.Update(static_cast<std::int64_t>(set.steps()));
  h.Update(static_cast<std::int64_t>(set.clamp_nonnegative() ? 1 : 0));
  h.Update(set.log_scale_g());
  for (int k = 0; k < set.steps(); ++k) {
    h.Update(static_cast<std::int64_t>(k));
    if (!set.Has(k)) {
      h.Update(static_cast<std::int64_t>(-1));
      continue;
    }
    const Mlp& net = set.net(k);
    h.Update(static_cast<std::int64_t>(net.layer_sizes().size()));
    for (int s : net.layer_sizes()) h.Update(static_cast<std::int64_t>(s));
    const Eigen::VectorXd& p = net.params();
    h.Update(static_cast<std::int64_t>(p.size()));
    for (Eigen::Index i = 0; i < p.size(); ++i) h.Update(p(i));
    const MlpNormalization& n = net.normalization();
    for (Eigen::Index i = 0; i < net.inputs(); ++i) {
      h.Update(n.input_offset.size() > i ? n.input_offset(i) : 0.0);
      h.Update(n.input_scale.size() > i ? n.input_scale(i) : 1.0);
    }
    h.Update(n.output_offset);
    h.Update(n.output_scale);
  }
  return h.HexDigest();
}

void SaveModelSetJson(const std::string& path, const AdpModelSet& set,
                      const std::string& config_digest, const std::string& cycle_digest) {
  if (!set.Complete()) throw std::runtime_error(path + ": model set is incomplete");
  nlohmann::json j = Header(kFormat, set, config_digest, cycle_digest);
  j["model_digest"] = ModelSetDigest(set);
  nlohmann::json models = nlohmann::json::array();
  for (int k = 0; k < set.steps(); ++k) models.push_back(ModelToJson(set, k));
  j["models"] = std::move(models);
  WriteAtomically(path, j);
}

AdpModelSet LoadModelSetJson(const std::string& path, const std::string& expected_config_digest,
                             const std::string& expected_cycle_digest) {
  const nlohmann::json j = ParseJsonFile(path);
  const ParsedHeader h = ParseHeader(j, path, kFormat, expected_config_digest, expected_cycle_digest);
  if (!j.contains("models") || !j.at("models").is_array() ||
      static_cast<int>(j.at("models").size()) != h.steps) {
    throw LoadError(path + ": field 'models' must hold " + std::to_string(h.steps) + " entries");
  }
  const nlohmann::json& models = j.at("models");
  AdpModelSet set(h.mode, h.steps, h.clamp, h.log_scale);
  for (int k = 0; k < h.steps; ++k) {
    ModelFromJson(models[static_cast<std::size_t>(k)], h.mode, k,
                  path + ": models[" + std::to_string(k) + "]", &set);
  }
  if (j.contains("model_digest") && j.at("model_digest").is_string() &&
      j.at("model_digest").get<std::string>() != ModelSetDigest(set)) {
    throw LoadError(path + ": model_digest does not match the stored models (corrupted file)");
  }
  return set;
}

std::string StepChecksum(const AdpModelSet& set, int k) {
  if (!set.Has(k)) throw std::invalid_argument("StepChecksum: step " + std::to_string(k) + " is not trained");
  Sha256 h;
  h.Update(std::string_view("powerflex-model-step"));
  h.Update(std::string_view(ToString(set.mode())));
  h.Update(static_cast<std::int64_t>(set.steps()));
  h.Update(static_cast<std::int64_t>(set.clamp_nonnegative() ? 1 : 0));
  h.Update(set.log_scale_g());
  h.Update(static_cast<std::int64_t>(k));
  const Mlp& net = set.net(k);
  h.Update(static_cast<std::int64_t>(net.layer_sizes().size()));
  for (int s : net.layer_sizes()) h.Update(static_cast<std::int64_t>(s));
  const Eigen::VectorXd& p = net.params();
  for (Eigen::Index i = 0; i < p.size(); ++i) h.Update(p(i));
  const MlpNormalization& n = net.normalization();
  for (Eigen::Index i = 0; i < net.inputs(); ++i) {
    h.Update(n.input_offset.size() > i ? n.input_offset(i) : 0.0);
    h.Update(n.input_scale.size() > i ? n.input_scale(i) : 1.0);
  }
  h.Update(n.output_offset);
  h.Update(n.output_scale);
  const FitSummary& f = set.fit(k);
  h.Update(static_cast<std::int64_t>(f.iterations));
  h.Update(std::string_view(ToString(f.termination)));
  h.Update(f.train_rmse);
  h.Update(f.holdout_rmse);
  h.Update(f.effective_params);
  return h.HexDigest();
}

void LoadModelStepJson(const std::string& path, const std::string& expected_config_digest,
                       const std::string& expected_cycle_digest, int k, AdpModelSet* set) {
  if (set == nullptr) throw std::invalid_argument("LoadModelStepJson: null set");
  const nlohmann::json j = ParseJsonFile(path);
  const ParsedHeader h =
      ParseHeader(j, path, "powerflex-model-step", expected_config_digest, expected_cycle_digest);
  if (h.mode != set->mode() || h.steps != set->steps() || h.clamp != set->clamp_nonnegative() ||
      h.log_scale != set->log_scale_g()) {
    throw LoadError(path + ": belongs to another job (mode, steps or target options differ)");
  }
  if (k < 0 || k >= h.steps) {
    throw LoadError(path + ": step " + std::to_string(k) + " outside [0, " + std::to_string(h.steps) + ")");
  }
  if (!j.contains("checksum") || !j.at("checksum").is_string()) {
    throw LoadError(path + ": missing field 'checksum'");
  }
  if (!j.contains("model")) throw LoadError(path + ": missing field 'model'");
  AdpModelSet scratch(h.mode, h.steps, h.clamp, h.log_scale);
  ModelFromJson(j.at("model"), h.mode, k, path + ": model", &scratch);
  const std::string stored = j.at("checksum").get<std::string>();
  const std::string actual = StepChecksum(scratch, k);
  if (stored != actual) {
    throw LoadError(path + ": checksum mismatch (stored " + stored + ", contents give " + actual +
                    "): corrupted checkpoint");
  }
  set->Set(k, scratch.net(k), scratch.fit(k));
}

}  // namespace powerflex::io
