#include "powerflex/app/suite.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "powerflex/app/experiment.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/io/atomic_file.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/run_outputs.h"

namespace powerflex::app {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string Fixed(double v, int digits) {
  if (!std::isfinite(v)) return "n/a";
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << v;
  return os.str();
}

std::string Signed(double v, int digits) {
  if (!std::isfinite(v)) return "n/a";
  return (v >= 0.0 ? "+" : "") + Fixed(v, digits);
}

// JSON number, or null for NaN/inf (nlohmann would write null anyway; explicit is clearer).
nlohmann::json Num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
double NumOr(const nlohmann::json& j, const char* key, double fallback = kNaN) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

// 100 (value - reference) / reference, or NaN when the reference is too small for a ratio
// to mean anything (as FormatExperimentTable: below 0.5 g).
double PercentOf(double value, double reference) {
  if (!(std::abs(reference) >= 0.5) || !std::isfinite(value)) return kNaN;
  return 100.0 * (value - reference) / reference;
}

// The JSON object in a file, or null when it is missing or not a complete JSON object (a run
// killed while writing it).
nlohmann::json ReadJsonObject(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return nullptr;
  const std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  return j.is_object() ? j : nlohmann::json();
}

// SHA-256 of this executable, so results.json can say whether resumed runs came from the
// same build. "unknown" when /proc/self/exe cannot be read.
std::string BinaryDigest() {
  static const std::string digest = [] {
    std::ifstream f("/proc/self/exe", std::ios::binary);
    if (!f) return std::string("unknown");
    io::Sha256 sha;
    char buf[1 << 16];
    while (f.read(buf, sizeof(buf)) || f.gcount() > 0) {
      sha.Update(buf, static_cast<std::size_t>(f.gcount()));
    }
    return sha.HexDigest();
  }();
  return digest;
}

// The methods of this build, by their names in a suite file.
std::optional<Method> MethodByName(const std::string& name) {
  for (Method m : {Method::kDp, Method::kAdp, Method::kEcms}) {
    if (name == ToString(m)) return m;
  }
  return std::nullopt;
}

std::string MethodTitle(const std::string& method) {
  std::string out = method;
  for (char& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

// Relative cost per window step of each kind of run, from runs on 2 cores (NGSIM lane 1
// leader and UDDS 190-250 s, default config): fixed ADP ~0.75 s/step, flexible ADP ~1.1,
// flexible DP ~0.85; fixed DP and ECMS a few ms per step. Only the ETA depends on them.
double CostPerStep(Method method, Mode mode) {
  if (method == Method::kAdp) return mode == Mode::kFlexible ? 1.1 : 0.75;
  if (method == Method::kDp) return mode == Mode::kFlexible ? 0.85 : 0.01;
  return 0.01;  // ECMS: a bisection over fixed-demand closed loops
}

struct PlannedRun {
  std::size_t window = 0;
  std::string name;  ///< "<mode>-<method>[-seed<N>]"
  std::string dir;
  Method method = Method::kDp;
  Mode mode = Mode::kFixed;
  std::optional<std::uint64_t> seed;
  SolveInputs inputs;
  std::string config_digest;
  std::string method_config_digest;
  std::string cycle_digest;
  double cost = 0.0;
  nlohmann::json resumed;  ///< the earlier summary when --resume may skip it
};

struct WindowKappa {
  double kappa = 0.0;
  std::string source;
  nlohmann::json fit;  ///< null unless fitted
  bool reused = false;
};

// kappa once per window (DESIGN.md section 3), cached in <window>/kappa.json for --resume.
WindowKappa KappaFor(const SuiteOptions& opt, const EngineMapData& engine, const PreparedWindow& w,
                     const std::string& window_dir) {
  WindowKappa k;
  if (opt.config.fuel_comp.kappa_g_per_unit_soc) {
    k.kappa = *opt.config.fuel_comp.kappa_g_per_unit_soc;
    k.source = "config";
    return k;
  }
  const std::string config_digest = io::ConfigDigest(opt.config);
  const std::string cycle_digest = io::CycleDigest(w.cycle);
  const std::string path = window_dir + "/kappa.json";
  if (opt.resume) {
    const nlohmann::json cached = ReadJsonObject(path);
    if (cached.is_object() && cached.value("config_digest", "") == config_digest &&
        cached.value("cycle_digest", "") == cycle_digest &&
        cached.contains("kappa_g_per_unit_soc") && cached["kappa_g_per_unit_soc"].is_number()) {
      k.kappa = cached["kappa_g_per_unit_soc"].get<double>();
      k.source = cached.value("kappa_source", "fitted");
      k.fit = cached.value("kappa_fit", nlohmann::json());
      k.reused = true;
      return k;
    }
  }
  const KappaFit fit =
      FitKappa(opt.config, engine, w.cycle, DefaultKappaTargets(opt.config), 0.002, opt.threads);
  k.kappa = fit.ok ? fit.kappa_g_per_unit_soc : 0.0;
  k.source = fit.ok ? "fitted" : "fit failed";
  k.fit = {{"final_soc", fit.final_soc},
           {"fuel_g", fit.fuel_g},
           {"r_squared", fit.r_squared},
           {"ok", fit.ok}};
  std::filesystem::create_directories(window_dir);
  io::WriteFileAtomically(path, nlohmann::json{{"config_digest", config_digest},
                                           {"cycle_digest", cycle_digest},
                                           {"kappa_g_per_unit_soc", k.kappa},
                                           {"kappa_source", k.source},
                                           {"kappa_fit", k.fit}}
                                    .dump(2) +
                                "\n");
  return k;
}

// The earlier summary of a run when it was produced with the same inputs (the config as far
// as the method reads it: MethodConfigDigest), else null. A summary without
// method_config_digest (older binaries) must match the whole config.
nlohmann::json ResumableSummary(const PlannedRun& r) {
  const nlohmann::json s = ReadJsonObject(r.dir + "/summary.json");
  if (!s.is_object()) return nullptr;
  const bool same_config = s.contains("method_config_digest")
                               ? s.value("method_config_digest", "") == r.method_config_digest
                               : s.value("config_digest", "") == r.config_digest;
  if (!same_config ||
      s.value("cycle_digest", "") != r.cycle_digest || s.value("mode", "") != ToString(r.mode) ||
      s.value("method", "") != ToString(r.method) || !s.contains("fuel_comp_g")) {
    return nullptr;
  }
  return s;
}

std::string RunTitle(const PlannedRun& r, const PreparedWindow& w) {
  std::string t = w.spec.label + ", " + MethodTitle(ToString(r.method)) + ", " + ToString(r.mode);
  if (r.seed) t += ", seed " + std::to_string(*r.seed);
  return t;
}

std::string Describe(const io::SuiteSpec& spec, std::size_t index) {
  const io::SuiteWindowSpec& w = spec.windows[index];
  return spec.source + ":" + std::to_string(w.line) + ": windows[" + std::to_string(index) + "] (" +
         w.label + ")";
}

// Aggregates of one window from its run entries (the objects of results.json).
nlohmann::json WindowAggregates(const nlohmann::json& runs, const ProblemBounds& bounds,
                                const std::vector<std::string>& methods) {
  std::map<std::pair<std::string, std::string>, std::vector<nlohmann::json>> groups;
  for (const nlohmann::json& r : runs) {
    groups[{r.value("method", ""), r.value("mode", "")}].push_back(r.at("summary"));
  }
  auto mean_of = [&](const std::string& method, const std::string& mode) {
    const auto it = groups.find({method, mode});
    return it == groups.end() ? kNaN : AggregateFuel(it->second, bounds).mean_g;
  };
  nlohmann::json out = nlohmann::json::array();
  for (const std::string& method : {std::string("adp"), std::string("dp"), std::string("ecms")}) {
    if (std::find(methods.begin(), methods.end(), method) == methods.end()) continue;
    for (const std::string& mode : {std::string("flexible"), std::string("fixed")}) {
      const auto it = groups.find({method, mode});
      if (it == groups.end()) continue;
      const FuelStats st = AggregateFuel(it->second, bounds);
      nlohmann::json a;
      a["method"] = method;
      a["mode"] = mode;
      a["runs"] = st.runs;
      a["terminal_met"] = st.feasible;
      a["terminal_met_all"] = st.terminal_met_all;
      a["mean_g"] = Num(st.mean_g);
      a["min_g"] = Num(st.min_g);
      a["max_g"] = Num(st.max_g);
      a["spread_g"] = Num(st.spread_g);
      a["spread_percent"] = Num(st.spread_percent);
      // Flexible against fixed for the same method: (fixed - flexible) / fixed.
      const double fixed = mean_of(method, "fixed");
      a["flexible_vs_fixed_percent"] =
          mode == "flexible" ? Num(-PercentOf(st.mean_g, fixed)) : nlohmann::json();
      // (method - DP) / DP for the same demand mode.
      a["vs_dp_percent"] =
          method != "dp" ? Num(PercentOf(st.mean_g, mean_of("dp", mode))) : nlohmann::json();
      out.push_back(a);
    }
  }
  return out;
}

}  // namespace

bool TerminalSetMet(const nlohmann::json& s, const ProblemBounds& b) {
  if (!s.is_object() || !s.value("feasible", false)) return false;
  const double dx = NumOr(s, "terminal_dx_m");
  const double dv = NumOr(s, "terminal_dv_mps");
  const double soc = NumOr(s, "terminal_soc");
  constexpr double kSlack = 1e-9;
  auto in = [](double v, const Interval& i) {
    return std::isfinite(v) && v >= i.lo - kSlack && v <= i.hi + kSlack;
  };
  return in(dx, b.terminal_dx_m) && in(dv, b.terminal_dv_mps) && in(soc, b.terminal_soc);
}

FuelStats AggregateFuel(const std::vector<nlohmann::json>& summaries, const ProblemBounds& bounds) {
  FuelStats st;
  st.runs = static_cast<int>(summaries.size());
  st.mean_g = st.min_g = st.max_g = st.spread_g = st.spread_percent = kNaN;
  std::vector<double> values;
  for (const nlohmann::json& s : summaries) {
    const double v = NumOr(s, "fuel_comp_g");
    if (TerminalSetMet(s, bounds) && std::isfinite(v)) values.push_back(v);
  }
  st.feasible = static_cast<int>(values.size());
  st.terminal_met_all = st.runs > 0 && st.feasible == st.runs;
  if (values.empty()) return st;
  double sum = 0.0;
  for (double v : values) sum += v;
  st.min_g = *std::min_element(values.begin(), values.end());
  st.max_g = *std::max_element(values.begin(), values.end());
  // The rounded mean of equal values can fall one ulp outside them (five seeds of
  // 6.84428771745243 g average to 6.8442877174524295 g): keep it in [min, max].
  st.mean_g = std::clamp(sum / static_cast<double>(values.size()), st.min_g, st.max_g);
  st.spread_g = st.max_g - st.min_g;
  st.spread_percent = st.mean_g != 0.0 ? 100.0 * st.spread_g / st.mean_g : kNaN;
  return st;
}

GateReport EvaluateGate(const std::vector<GateWindowInput>& windows, const GateOptions& o) {
  GateReport report;
  auto add = [&](GateCheck c) {
    if (c.evaluated) {
      ++report.evaluated;
      if (c.pass) ++report.passed;
    }
    report.checks.push_back(std::move(c));
  };
  auto seed_name = [](const GateWindowInput& w, std::size_t i) {
    return "seed " + (i < w.seeds.size() ? std::to_string(w.seeds[i]) : std::to_string(i));
  };
  // Seed by seed: margin(i) = tolerance(i) - measured(i); the check passes when every seed
  // has its values and the smallest margin is >= 0. `measure` returns {measured, tolerance,
  // text} or nullopt when a value is missing.
  struct Measured {
    double measured;
    double tolerance;
    std::string text;
  };
  auto per_seed = [&](const GateWindowInput& w, const char* criterion,
                      const std::function<std::optional<Measured>(std::size_t)>& measure) {
    GateCheck c;
    c.window = w.label;
    c.criterion = criterion;
    c.evaluated = true;
    c.margin_g = std::numeric_limits<double>::infinity();
    std::string missing;
    std::string worst;
    for (std::size_t i = 0; i < w.seeds.size(); ++i) {
      const std::optional<Measured> m = measure(i);
      if (!m) {
        missing += (missing.empty() ? "" : ", ") + seed_name(w, i);
        continue;
      }
      const double margin = m->tolerance - m->measured;
      if (margin < c.margin_g) {
        c.margin_g = margin;
        worst = "worst " + seed_name(w, i) + ": " + m->text;
      }
    }
    if (!missing.empty()) {
      c.pass = false;
      c.margin_g = kNaN;
      c.detail = "no value that met the terminal set for " + missing;
    } else if (w.seeds.empty()) {
      c.pass = false;
      c.margin_g = kNaN;
      c.detail = "no seed";
    } else {
      c.pass = c.margin_g >= 0.0;
      c.detail = worst;
    }
    add(c);
  };
  auto not_applicable = [&](const GateWindowInput& w, const char* criterion, std::string why) {
    GateCheck c;
    c.window = w.label;
    c.criterion = criterion;
    c.evaluated = false;
    c.margin_g = kNaN;
    c.detail = std::move(why);
    add(c);
  };

  for (const GateWindowInput& w : windows) {
    // 1. Flexible ADP <= fixed ADP + max(P % of fixed, G g), seed s against seed s.
    if (!w.has_adp) {
      not_applicable(w, kGateFlexLeFixed, "ADP not run");
    } else {
      per_seed(w, kGateFlexLeFixed, [&](std::size_t i) -> std::optional<Measured> {
        if (i >= w.adp_fixed_g.size() || i >= w.adp_flexible_g.size() || !w.adp_fixed_g[i] ||
            !w.adp_flexible_g[i]) {
          return std::nullopt;
        }
        const double fixed = *w.adp_fixed_g[i];
        const double flex = *w.adp_flexible_g[i];
        const double tol =
            std::max(o.flex_vs_fixed_percent / 100.0 * std::abs(fixed), o.flex_vs_fixed_g);
        return Measured{flex - fixed, tol,
                        "flexible " + Fixed(flex, 3) + " g vs fixed " + Fixed(fixed, 3) +
                            " g + tolerance " + Fixed(tol, 3) + " g"};
      });
    }
    // 2. |flexible ADP - flexible DP| <= max(P % of DP, G g), every seed.
    if (!w.has_adp || !w.has_dp) {
      not_applicable(w, kGateFlexAdpVsDp, "needs ADP and DP");
    } else {
      per_seed(w, kGateFlexAdpVsDp, [&](std::size_t i) -> std::optional<Measured> {
        if (i >= w.adp_flexible_g.size() || !w.adp_flexible_g[i] || !w.dp_flexible_g) {
          return std::nullopt;
        }
        const double adp = *w.adp_flexible_g[i];
        const double dp = *w.dp_flexible_g;
        const double tol =
            std::max(o.flex_adp_vs_dp_percent / 100.0 * std::abs(dp), o.flex_adp_vs_dp_g);
        return Measured{std::abs(adp - dp), tol,
                        "ADP " + Fixed(adp, 3) + " g vs DP " + Fixed(dp, 3) + " g (" +
                            Signed(100.0 * (adp - dp) / dp, 2) + " %), tolerance " + Fixed(tol, 3) +
                            " g"};
      });
    }
    // 3. |fixed ADP - fixed DP| <= P % of DP, every seed.
    if (!w.has_adp || !w.has_dp) {
      not_applicable(w, kGateFixedAdpVsDp, "needs ADP and DP");
    } else {
      per_seed(w, kGateFixedAdpVsDp, [&](std::size_t i) -> std::optional<Measured> {
        if (i >= w.adp_fixed_g.size() || !w.adp_fixed_g[i] || !w.dp_fixed_g) return std::nullopt;
        const double adp = *w.adp_fixed_g[i];
        const double dp = *w.dp_fixed_g;
        const double tol = o.fixed_adp_vs_dp_percent / 100.0 * std::abs(dp);
        return Measured{std::abs(adp - dp), tol,
                        "ADP " + Fixed(adp, 3) + " g vs DP " + Fixed(dp, 3) + " g (" +
                            Signed(100.0 * (adp - dp) / dp, 2) + " %), tolerance " + Fixed(tol, 3) +
                            " g"};
      });
    }
    // 4. Seed spread <= max(P % of the mean, G g), each ADP demand mode.
    for (const auto& [criterion, values] : {std::pair{kGateSpreadFixed, &w.adp_fixed_g},
                                            std::pair{kGateSpreadFlexible, &w.adp_flexible_g}}) {
      if (!w.has_adp) {
        not_applicable(w, criterion, "ADP not run");
        continue;
      }
      if (w.seeds.size() < 2) {
        not_applicable(w, criterion, "a single seed");
        continue;
      }
      GateCheck c;
      c.window = w.label;
      c.criterion = criterion;
      c.evaluated = true;
      std::vector<double> v;
      std::string missing;
      for (std::size_t i = 0; i < w.seeds.size(); ++i) {
        if (i < values->size() && (*values)[i]) {
          v.push_back(*(*values)[i]);
        } else {
          missing += (missing.empty() ? "" : ", ") + seed_name(w, i);
        }
      }
      if (!missing.empty()) {
        c.pass = false;
        c.margin_g = kNaN;
        c.detail = "no value that met the terminal set for " + missing;
      } else {
        double sum = 0.0;
        for (double x : v) sum += x;
        const double mean = sum / static_cast<double>(v.size());
        const double spread =
            *std::max_element(v.begin(), v.end()) - *std::min_element(v.begin(), v.end());
        const double tol = std::max(o.spread_percent / 100.0 * std::abs(mean), o.spread_g);
        c.margin_g = tol - spread;
        c.pass = c.margin_g >= 0.0;
        c.detail = "spread " + Fixed(spread, 3) + " g (" +
                   (mean != 0.0 ? Fixed(100.0 * spread / mean, 2) : std::string("n/a")) +
                   " % of mean " + Fixed(mean, 3) + " g), tolerance " + Fixed(tol, 3) + " g";
      }
      add(c);
    }
    // 5. Every run met the terminal set.
    {
      GateCheck c;
      c.window = w.label;
      c.criterion = kGateTerminal;
      c.evaluated = true;
      c.pass = w.runs > 0 && w.runs_terminal_met == w.runs;
      c.margin_g = static_cast<double>(w.runs_terminal_met - w.runs);
      c.detail = std::to_string(w.runs_terminal_met) + " of " + std::to_string(w.runs) +
                 " runs met the terminal set";
      add(c);
    }
  }

  // The suite mean: over windows, each window's mean over seeds of flexible ADP, against the
  // mean over windows of flexible DP.
  const bool any_adp_dp = std::any_of(windows.begin(), windows.end(),
                                      [](const auto& w) { return w.has_adp && w.has_dp; });
  GateCheck c;
  c.window = "suite";
  c.criterion = kGateSuiteMean;
  c.margin_g = kNaN;
  if (!any_adp_dp) {
    c.evaluated = false;
    c.detail = "needs ADP and DP";
    add(c);
    return report;
  }
  c.evaluated = true;
  double adp_sum = 0.0;
  double dp_sum = 0.0;
  std::string missing;
  for (const GateWindowInput& w : windows) {
    double s = 0.0;
    bool ok = w.dp_flexible_g.has_value() && !w.seeds.empty();
    for (std::size_t i = 0; i < w.seeds.size() && ok; ++i) {
      ok = i < w.adp_flexible_g.size() && w.adp_flexible_g[i].has_value();
      if (ok) s += *w.adp_flexible_g[i];
    }
    if (!ok) {
      missing += (missing.empty() ? "" : ", ") + w.label;
      continue;
    }
    adp_sum += s / static_cast<double>(w.seeds.size());
    dp_sum += *w.dp_flexible_g;
  }
  if (!missing.empty()) {
    c.pass = false;
    c.detail = "no flexible ADP or DP value that met the terminal set for " + missing;
  } else {
    const double n = static_cast<double>(windows.size());
    const double adp = adp_sum / n;
    const double dp = dp_sum / n;
    const double tol = o.flex_adp_vs_dp_suite_percent / 100.0 * std::abs(dp);
    c.margin_g = tol - std::abs(adp - dp);
    c.pass = c.margin_g >= 0.0;
    c.detail = "mean over " + std::to_string(windows.size()) + " windows: ADP " + Fixed(adp, 3) +
               " g vs DP " + Fixed(dp, 3) + " g (" +
               (dp != 0.0 ? Signed(100.0 * (adp - dp) / dp, 2) : std::string("n/a")) +
               " %), tolerance " + Fixed(tol, 3) + " g";
  }
  add(c);
  return report;
}

nlohmann::json GateToJson(const GateReport& report) {
  nlohmann::json checks = nlohmann::json::array();
  for (const GateCheck& c : report.checks) {
    checks.push_back({{"window", c.window},
                      {"criterion", c.criterion},
                      {"evaluated", c.evaluated},
                      {"pass", c.pass},
                      {"margin_g", Num(c.margin_g)},
                      {"detail", c.detail}});
  }
  return {{"checks", checks},
          {"evaluated", report.evaluated},
          {"passed", report.passed},
          {"all_pass", report.AllPass()}};
}

std::vector<GateWindowInput> GateInputsFromResults(const nlohmann::json& results) {
  std::vector<GateWindowInput> out;
  const nlohmann::json& suite = results.at("suite");
  const std::vector<std::uint64_t> seeds = suite.at("seeds").get<std::vector<std::uint64_t>>();
  const std::vector<std::string> methods = suite.at("methods").get<std::vector<std::string>>();
  const auto has = [&](const char* m) {
    return std::find(methods.begin(), methods.end(), m) != methods.end();
  };
  for (const nlohmann::json& w : results.at("windows")) {
    GateWindowInput in;
    in.label = w.value("label", "");
    in.seeds = seeds;
    in.has_adp = has("adp");
    in.has_dp = has("dp");
    in.adp_fixed_g.assign(seeds.size(), std::nullopt);
    in.adp_flexible_g.assign(seeds.size(), std::nullopt);
    for (const nlohmann::json& r : w.at("runs")) {
      ++in.runs;
      const bool met = r.value("terminal_met", false);
      if (met) ++in.runs_terminal_met;
      const nlohmann::json& s = r.at("summary");
      const std::optional<double> v =
          met && s.contains("fuel_comp_g") && s["fuel_comp_g"].is_number()
              ? std::optional<double>(s["fuel_comp_g"].get<double>())
              : std::nullopt;
      const std::string method = r.value("method", "");
      const std::string mode = r.value("mode", "");
      if (method == "dp") {
        (mode == "fixed" ? in.dp_fixed_g : in.dp_flexible_g) = v;
      } else if (method == "adp" && r.contains("seed") && r["seed"].is_number_integer() &&
                 (r["seed"].is_number_unsigned() || r["seed"].get<std::int64_t>() >= 0)) {
        const auto seed = r["seed"].get<std::uint64_t>();
        const auto it = std::find(seeds.begin(), seeds.end(), seed);
        if (it == seeds.end()) continue;
        const auto i = static_cast<std::size_t>(it - seeds.begin());
        (mode == "fixed" ? in.adp_fixed_g : in.adp_flexible_g)[i] = v;
      }
    }
    out.push_back(std::move(in));
  }
  return out;
}

std::string FormatSuiteMarkdown(const nlohmann::json& results, const GateOptions& o) {
  std::ostringstream os;
  const nlohmann::json& suite = results.at("suite");
  const nlohmann::json& windows = results.at("windows");
  std::string seeds;
  for (const auto& s : suite.at("seeds")) seeds += (seeds.empty() ? "" : ", ") + s.dump();
  std::string methods;
  for (const auto& m : suite.at("methods")) {
    methods += (methods.empty() ? "" : ", ") + MethodTitle(m.get<std::string>());
  }
  os << "# Benchmark suite: " << suite.value("file", "?")
     << (suite.value("quick", false) ? " (--quick)" : "") << "\n\n";
  os << "Config: " << suite.value("config", "?") << " (digest "
     << suite.value("config_digest", "").substr(0, 12) << "); methods " << methods << "; seeds "
     << seeds << "; " << windows.size() << " of " << suite.value("windows_total", 0) << " windows";
  if (results.value("partial", false))
    os << " (**partial**: the suite is still running or was stopped)";
  os << "; " << results.value("runs", 0) << " runs (" << results.value("resumed", 0)
     << " taken from an earlier run by --resume).\n";
  if (results.contains("binaries") && results["binaries"].size() > 1) {
    os << "\n**Warning:** the runs come from " << results["binaries"].size()
       << " different powerflex binaries (--resume across a rebuild); see results.json.\n";
  }
  os << "\n| Window | Method | Demand | Runs | Fuel_comp mean (g) | min (g) | max (g) | "
        "Seed spread (g) | Seed spread (% of mean) | Terminal set met | Flexible vs fixed (%) | "
        "vs DP, same demand (%) |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const nlohmann::json& w : windows) {
    for (const nlohmann::json& a : w.at("aggregates")) {
      const bool multi = a.value("method", "") == "adp";
      os << "| " << w.value("label", "") << " (" << w.value("steps", 0) << " s) | "
         << MethodTitle(a.value("method", "")) << " | " << a.value("mode", "") << " | "
         << a.value("runs", 0) << " | " << Fixed(NumOr(a, "mean_g"), 2) << " | "
         << (multi ? Fixed(NumOr(a, "min_g"), 2) : "-") << " | "
         << (multi ? Fixed(NumOr(a, "max_g"), 2) : "-") << " | "
         << (multi ? Fixed(NumOr(a, "spread_g"), 3) : "-") << " | "
         << (multi ? Fixed(NumOr(a, "spread_percent"), 2) : "-") << " | "
         << (a.value("terminal_met_all", false) ? "yes" : "**no**") << " | "
         << (a.value("mode", "") == "flexible" ? Fixed(NumOr(a, "flexible_vs_fixed_percent"), 1)
                                               : "")
         << " | " << (a.value("method", "") != "dp" ? Fixed(NumOr(a, "vs_dp_percent"), 1) : "")
         << " |\n";
    }
  }
  os << "\nFuel_comp = Fuel - kappa (SoC_N - SoC_0), Eq. (37), kappa fitted once per window. "
        "Mean, min and max over the seeds that met the terminal set (DP and ECMS: one run). "
        "\"Flexible vs fixed\" is (fixed - flexible) / fixed of the means, same method; "
        "\"vs DP\" is (method - DP) / DP of the means, same demand mode (n/a below 0.5 g).\n";

  const GateReport gate = EvaluateGate(GateInputsFromResults(results), o);
  static const std::vector<std::pair<const char*, const char*>> kColumns = {
      {kGateFlexLeFixed, "flexible ADP <= fixed ADP"},
      {kGateFlexAdpVsDp, "flexible ADP vs DP (every seed)"},
      {kGateFixedAdpVsDp, "fixed ADP vs DP"},
      {kGateSpreadFixed, "seed spread, fixed ADP"},
      {kGateSpreadFlexible, "seed spread, flexible ADP"},
      {kGateTerminal, "terminal set, every run"}};
  auto cell = [](const GateCheck& c) -> std::string {
    if (!c.evaluated) return "n/a";
    const std::string margin =
        c.criterion == std::string(kGateTerminal) ? "" : " (" + Signed(c.margin_g, 3) + " g)";
    return (c.pass ? "pass" : "**FAIL**") + margin;
  };
  os << "\n## Quality gate\n\n| Window |";
  for (const auto& col : kColumns) os << " " << col.second << " |";
  os << "\n|---|";
  for (std::size_t i = 0; i < kColumns.size(); ++i) os << "---|";
  os << "\n";
  const GateCheck* suite_check = nullptr;
  std::map<std::string, std::map<std::string, const GateCheck*>> by_window;
  std::vector<std::string> order;
  for (const GateCheck& c : gate.checks) {
    if (c.criterion == std::string(kGateSuiteMean)) {
      suite_check = &c;
      continue;
    }
    if (by_window.find(c.window) == by_window.end()) order.push_back(c.window);
    by_window[c.window][c.criterion] = &c;
  }
  for (const std::string& label : order) {
    os << "| " << label << " |";
    for (const auto& col : kColumns) {
      const auto it = by_window[label].find(col.first);
      os << " " << (it == by_window[label].end() ? std::string("n/a") : cell(*it->second)) << " |";
    }
    os << "\n";
  }
  if (suite_check != nullptr) {
    os << "\nSuite mean, flexible ADP vs flexible DP (within "
       << Fixed(o.flex_adp_vs_dp_suite_percent, 2) << " %): " << cell(*suite_check) << "; "
       << suite_check->detail << ".\n";
  }
  os << "\n**Quality gate: " << gate.passed << " of " << gate.evaluated << " criteria pass"
     << (results.value("partial", false) ? " (partial results)" : "") << ".**\n";
  bool any_fail = false;
  for (const GateCheck& c : gate.checks) {
    if (c.evaluated && !c.pass) {
      if (!any_fail) os << "\nFailed:\n\n";
      any_fail = true;
      os << "- " << c.window << ", " << c.criterion << ": " << c.detail << "\n";
    }
  }
  auto pct = [](double v) { return Fixed(v, 2) + " %"; };
  os << "\nCriteria (margin = tolerance - measured at the worst seed; \"P or G\" is the larger "
        "of the two): flexible ADP <= fixed ADP + ("
     << pct(o.flex_vs_fixed_percent) << " or " << Fixed(o.flex_vs_fixed_g, 3)
     << " g), seed s against seed s; |flexible ADP - flexible DP| <= ("
     << pct(o.flex_adp_vs_dp_percent) << " or " << Fixed(o.flex_adp_vs_dp_g, 3)
     << " g) on every seed, and <= " << pct(o.flex_adp_vs_dp_suite_percent)
     << " on the suite mean (mean over windows of each window's mean over seeds); |fixed ADP "
        "- fixed DP| <= "
     << pct(o.fixed_adp_vs_dp_percent) << " on every seed; seed spread (max - min) <= ("
     << pct(o.spread_percent) << " of the mean or " << Fixed(o.spread_g, 3)
     << " g) for each ADP demand mode (n/a with one seed); every run met the terminal set. A "
        "criterion that needs a run that did not meet the terminal set fails.\n";
  return os.str();
}

std::vector<std::uint64_t> SelectedSeeds(const SuiteOptions& opt) {
  std::vector<std::uint64_t> seeds = opt.quick ? opt.spec.quick_seeds : opt.spec.seeds;
  if (opt.seeds) {
    const int n = *opt.seeds;
    if (n < 1 || n > static_cast<int>(seeds.size())) {
      throw std::invalid_argument(
          "--seeds " + std::to_string(n) + ": must be in 1.." + std::to_string(seeds.size()) +
          " (the " + (opt.quick ? "quick_seeds" : "seeds") + " of " + opt.spec.source + ")");
    }
    seeds.resize(static_cast<std::size_t>(n));
  }
  return seeds;
}

std::vector<PreparedWindow> PrepareSuiteWindows(const SuiteOptions& opt) {
  for (const std::string& m : opt.spec.methods) {
    if (!MethodByName(m)) {
      throw io::LoadError(opt.spec.source + ": methods: \"" + m +
                          "\" is not available in this build of powerflex");
    }
  }
  std::vector<PreparedWindow> out;
  std::map<std::string, std::size_t> slugs;
  for (std::size_t i = 0; i < opt.spec.windows.size(); ++i) {
    const io::SuiteWindowSpec& w = opt.spec.windows[i];
    if (opt.quick && !w.quick) continue;
    PreparedWindow p;
    p.spec = w;
    p.slug = WindowSlug(w.label);
    const std::string where = Describe(opt.spec, i);
    if (p.slug.empty()) {
      throw io::LoadError(where + ": label: needs at least one letter or digit (directory name)");
    }
    if (const auto it = slugs.find(p.slug); it != slugs.end()) {
      throw io::LoadError(where + ": label: directory name \"" + p.slug + "\" is also that of " +
                          Describe(opt.spec, it->second));
    }
    slugs[p.slug] = i;
    const std::string path = opt.data_dir + "/" + w.file;
    if (!std::filesystem::is_regular_file(path)) {
      throw io::LoadError(where + ": file = \"" + w.file +
                          "\": no such file in the data "
                          "directory " +
                          opt.data_dir);
    }
    io::CycleLoadOptions copt;
    copt.vehicle = w.vehicle;
    copt.resample_dt_s = w.resample_dt_s;
    try {
      p.cycle = io::LoadDriveCycleCsv(path, copt);
      if (w.from_s || w.to_s) {
        p.cycle = p.cycle.Segment(w.from_s.value_or(0.0),
                                  w.to_s.value_or(p.cycle.Steps() * p.cycle.time_step_s));
      }
    } catch (const std::exception& e) {
      throw io::LoadError(where + ": " + e.what());
    }
    if (std::abs(p.cycle.time_step_s - opt.config.time_step_s) > 1e-9 * opt.config.time_step_s) {
      throw io::LoadError(where + ": the cycle's time step is " +
                          std::to_string(p.cycle.time_step_s) + " s but the config's " +
                          "time_step_s is " + std::to_string(opt.config.time_step_s) +
                          " s (set resample_dt_s)");
    }
    out.push_back(std::move(p));
  }
  if (out.empty()) {
    throw io::LoadError(opt.spec.source + ": no window has quick = true (needed by --quick)");
  }
  return out;
}

SuiteResult RunSuite(const SuiteOptions& opt, const ProgressSink& progress,
                     const std::function<void(const std::string&)>& note) {
  const auto t0 = Clock::now();
  const std::vector<PreparedWindow> windows = PrepareSuiteWindows(opt);
  const std::vector<std::uint64_t> seeds = SelectedSeeds(opt);
  const EngineMapData engine = io::LoadBundledEngine(opt.data_dir);
  std::filesystem::create_directories(opt.out_dir);

  // 1. kappa of every window (cheap: fixed-demand DP), so that every run's inputs and digests
  //    are known before the first run and --resume knows what it can skip.
  std::vector<WindowKappa> kappas;
  for (std::size_t i = 0; i < windows.size(); ++i) {
    if (progress) {
      progress(ProgressEvent{"kappa", static_cast<int>(i), static_cast<int>(windows.size()),
                             windows[i].spec.label});
    }
    kappas.push_back(KappaFor(opt, engine, windows[i], opt.out_dir + "/" + windows[i].slug));
  }
  if (progress) {
    progress(ProgressEvent{"kappa", static_cast<int>(windows.size()),
                           static_cast<int>(windows.size()), "done"});
  }

  // 2. The plan.
  std::vector<PlannedRun> plan;
  for (std::size_t wi = 0; wi < windows.size(); ++wi) {
    const PreparedWindow& w = windows[wi];
    for (const std::string& name : opt.spec.methods) {
      const Method method = *MethodByName(name);
      std::vector<std::pair<Mode, std::optional<std::uint64_t>>> runs;
      if (method == Method::kAdp) {
        for (std::uint64_t s : seeds) {
          runs.push_back({Mode::kFixed, s});
          runs.push_back({Mode::kFlexible, s});
        }
      } else if (method == Method::kDp) {
        runs = {{Mode::kFixed, std::nullopt}, {Mode::kFlexible, std::nullopt}};
      } else {
        runs = {{Mode::kFixed, std::nullopt}};  // ECMS: fixed demand only
      }
      for (const auto& [mode, seed] : runs) {
        PlannedRun r;
        r.window = wi;
        r.method = method;
        r.mode = mode;
        r.seed = seed;
        r.name = std::string(ToString(mode)) + "-" + ToString(method) +
                 (seed ? "-seed" + std::to_string(*seed) : "");
        r.dir = opt.out_dir + "/" + w.slug + "/" + r.name;
        r.inputs.config = opt.config;
        r.inputs.config.fuel_comp.kappa_g_per_unit_soc = kappas[wi].kappa;
        if (seed) r.inputs.config.adp.seed = *seed;
        r.inputs.cycle = w.cycle;
        r.inputs.engine = engine;
        r.inputs.mode = mode;
        r.inputs.method = method;
        r.inputs.threads = opt.threads;
        r.config_digest = io::ConfigDigest(r.inputs.config);
        r.method_config_digest = MethodConfigDigest(r.inputs.config, method);
        r.cycle_digest = io::CycleDigest(w.cycle);
        r.cost = std::max(1, w.cycle.Steps()) * CostPerStep(method, mode);
        if (opt.resume) r.resumed = ResumableSummary(r);
        plan.push_back(std::move(r));
      }
    }
  }
  double total_cost = 0.0;
  double done_cost = 0.0;
  for (const PlannedRun& r : plan) {
    total_cost += r.cost;
    if (r.resumed.is_object()) done_cost += r.cost;
  }
  const int n_runs = static_cast<int>(plan.size());
  auto report = [&](double done, const std::string& message) {
    if (!progress) return;
    const int permille =
        total_cost > 0.0 ? static_cast<int>(std::floor(1000.0 * done / total_cost)) : 1000;
    progress(ProgressEvent{"suite", std::min(permille, 1000), 1000, message});
  };

  // 3. The runs, window by window; results written after each window.
  nlohmann::json results;
  results["suite"] = {{"file", opt.spec.source},
                      {"quick", opt.quick},
                      {"seeds", seeds},
                      {"methods", opt.spec.methods},
                      {"config", opt.config_source},
                      {"config_digest", io::ConfigDigest(opt.config)},
                      {"config_json", io::ConfigToJson(opt.config)},
                      {"data_dir", opt.data_dir},
                      {"windows_total", windows.size()},
                      {"resume", opt.resume}};
  results["windows"] = nlohmann::json::array();
  std::set<std::string> binaries;
  SuiteResult out;
  out.runs = n_runs;
  int run_index = 0;
  report(done_cost, "run 1 of " + std::to_string(n_runs) + ": " +
                        RunTitle(plan.front(), windows[plan.front().window]));
  for (std::size_t wi = 0; wi < windows.size(); ++wi) {
    const PreparedWindow& w = windows[wi];
    nlohmann::json entry;
    entry["label"] = w.spec.label;
    entry["slug"] = w.slug;
    entry["file"] = w.spec.file;
    entry["vehicle"] = w.spec.vehicle ? nlohmann::json(*w.spec.vehicle) : nlohmann::json();
    entry["resample_dt_s"] = w.spec.resample_dt_s ? Num(*w.spec.resample_dt_s) : nlohmann::json();
    entry["from_s"] = w.spec.from_s ? Num(*w.spec.from_s) : nlohmann::json();
    entry["to_s"] = w.spec.to_s ? Num(*w.spec.to_s) : nlohmann::json();
    entry["quick"] = w.spec.quick;
    entry["cycle"] = w.cycle.name;
    entry["steps"] = w.cycle.Steps();
    entry["cycle_digest"] = io::CycleDigest(w.cycle);
    entry["kappa_g_per_unit_soc"] = kappas[wi].kappa;
    entry["kappa_source"] = kappas[wi].source;
    entry["kappa_reused"] = kappas[wi].reused;
    if (!kappas[wi].fit.is_null()) entry["kappa_fit"] = kappas[wi].fit;
    entry["runs"] = nlohmann::json::array();
    // The window's ADP runs share their exact tails (the seeds' tails are the same).
    const auto tails = std::make_shared<ExactTailCache>();
    for (PlannedRun& r : plan) {
      if (r.window != wi) continue;
      ++run_index;
      const std::string title = "run " + std::to_string(run_index) + " of " +
                                std::to_string(n_runs) + ": " + RunTitle(r, w);
      nlohmann::json summary;
      bool resumed = false;
      if (r.resumed.is_object()) {
        summary = r.resumed;
        resumed = true;
        ++out.resumed;
      } else {
        report(done_cost, title);
        const double base = done_cost;
        const ProgressSink inner = [&](const ProgressEvent& e) {
          double frac = 0.0;
          if ((e.phase == "adp" || e.phase == "dp" || e.phase == "ecms") && e.total > 0) {
            frac = std::clamp(static_cast<double>(e.done) / e.total, 0.0, 1.0);
          }
          report(base + frac * r.cost,
                 title + "; " + e.phase +
                     (e.total > 0 ? " " + std::to_string(e.done) + "/" + std::to_string(e.total)
                                  : std::string()));
        };
        // A copy, so the plan does not keep the window's tails (hundreds of MB per 60 s
        // window) alive after the window.
        SolveInputs inputs = r.inputs;
        if (r.method == Method::kAdp) inputs.exact_tails = tails;
        SolveOutput solved = Solve(inputs, progress ? inner : ProgressSink{});
        solved.summary["kappa_source"] = kappas[wi].source;
        solved.summary["suite"] = {{"window", w.spec.label},
                                   {"run", r.name},
                                   {"seed", r.seed ? nlohmann::json(*r.seed) : nlohmann::json()},
                                   {"binary_sha256", BinaryDigest()}};
        io::WriteRunOutputs(r.dir, solved);
        summary = solved.summary;
        done_cost += r.cost;
      }
      const bool met = TerminalSetMet(summary, opt.config.bounds);
      if (summary.contains("suite") && summary["suite"].is_object()) {
        binaries.insert(summary["suite"].value("binary_sha256", "unknown"));
      } else {
        binaries.insert("unknown");
      }
      entry["runs"].push_back({{"name", r.name},
                               {"dir", w.slug + "/" + r.name},
                               {"method", ToString(r.method)},
                               {"mode", ToString(r.mode)},
                               {"seed", r.seed ? nlohmann::json(*r.seed) : nlohmann::json()},
                               {"resumed", resumed},
                               {"terminal_met", met},
                               {"summary", summary}});
      if (note) {
        note(title + (resumed ? " (resumed)" : "") + ": Fuel_comp " +
             Fixed(NumOr(summary, "fuel_comp_g"), 3) + " g, " +
             (met ? "terminal set met" : "TERMINAL SET NOT MET") + ", " +
             Fixed(NumOr(summary, "wall_s"), 1) + " s");
      }
    }
    entry["aggregates"] = WindowAggregates(entry["runs"], opt.config.bounds, opt.spec.methods);
    results["windows"].push_back(entry);
    results["partial"] = wi + 1 < windows.size();
    results["runs"] = run_index;
    results["resumed"] = out.resumed;
    results["binaries"] = binaries;
    results["wall_s"] = SecondsSince(t0);
    const GateReport gate = EvaluateGate(GateInputsFromResults(results), opt.gate);
    results["gate"] = GateToJson(gate);
    const std::string md = FormatSuiteMarkdown(results, opt.gate);
    io::WriteFileAtomically(opt.out_dir + "/results.json", results.dump(2) + "\n");
    io::WriteFileAtomically(opt.out_dir + "/results.md", md);
    out.gate = gate;
    out.markdown = md;
  }
  report(total_cost, "done: " + std::to_string(n_runs) + " runs");
  out.results = results;
  return out;
}

}  // namespace powerflex::app
