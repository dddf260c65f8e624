#include "powerflex/io/config_loader.h"

#include <toml++/toml.h>

#include <charconv>
#include <cstdint>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

// Every config key, in file order: calls visit(section, key, field) with section "" for the
// top level. The one list that the parser, the TOML writer and the JSON writer share.
template <typename Config, typename Visitor>
void VisitFields(Config& c, Visitor& visit) {
  visit("", "time_step_s", c.time_step_s);
  visit("", "initial_state", c.initial_state);

  auto& v = c.vehicle;
  visit("vehicle", "mass_kg", v.mass_kg);
  visit("vehicle", "wheel_radius_m", v.wheel_radius_m);
  visit("vehicle", "ring_radius_m", v.ring_radius_m);
  visit("vehicle", "sun_radius_m", v.sun_radius_m);
  visit("vehicle", "rolling_coeff", v.rolling_coeff);
  visit("vehicle", "air_density_kg_m3", v.air_density_kg_m3);
  visit("vehicle", "drag_coeff", v.drag_coeff);
  visit("vehicle", "frontal_area_m2", v.frontal_area_m2);
  visit("vehicle", "final_drive_ratio", v.final_drive_ratio);
  visit("vehicle", "generator_eff", v.generator_eff);
  visit("vehicle", "motor_eff", v.motor_eff);
  visit("vehicle", "battery_voltage_V", v.battery_voltage_V);
  visit("vehicle", "battery_capacity_As", v.battery_capacity_As);
  visit("vehicle", "battery_resistance_ohm", v.battery_resistance_ohm);
  visit("vehicle", "gravity_m_s2", v.gravity_m_s2);

  auto& b = c.bounds;
  visit("bounds", "dx_m", b.dx_m);
  visit("bounds", "dv_mps", b.dv_mps);
  visit("bounds", "soc", b.soc);
  visit("bounds", "dT_Nm", b.dT_Nm);
  visit("bounds", "w_e_rad_s", b.w_e_rad_s);
  visit("bounds", "terminal_dx_m", b.terminal_dx_m);
  visit("bounds", "terminal_dv_mps", b.terminal_dv_mps);
  visit("bounds", "terminal_soc", b.terminal_soc);
  visit("bounds", "zero_cost_dx_m", b.zero_cost_dx_m);
  visit("bounds", "zero_cost_dv_mps", b.zero_cost_dv_mps);
  visit("bounds", "zero_cost_soc", b.zero_cost_soc);
  visit("bounds", "penalty_ceiling_g", b.penalty_ceiling_g);
  visit("bounds", "forbid_reverse", b.forbid_reverse);

  visit("input_grid", "w_e_step_rad_s", c.input_grid.w_e_step_rad_s);
  visit("input_grid", "dT_step_Nm", c.input_grid.dT_step_Nm);

  visit("engine", "torque_scale", c.engine.torque_scale);

  visit("reach", "cell_dx_m", c.reach.cell_dx_m);
  visit("reach", "cell_dv_mps", c.reach.cell_dv_mps);

  visit("dp", "soc_step", c.dp.soc_step);
  visit("dp", "fixed_soc_step", c.dp.fixed_soc_step);
  visit("dp", "rollout_candidates", c.dp.rollout_candidates);
  visit("dp", "dx_step_m", c.dp.dx_step_m);
  visit("dp", "dv_step_mps", c.dp.dv_step_mps);

  auto& a = c.adp;
  visit("adp", "samples_per_step", a.samples_per_step);
  visit("adp", "hidden_layers", a.hidden_layers);
  visit("adp", "max_iterations", a.max_iterations);
  visit("adp", "param_change_tol", a.param_change_tol);
  visit("adp", "stall_rmse_tol_g", a.stall_rmse_tol_g);
  visit("adp", "stall_window", a.stall_window);
  visit("adp", "warm_start", a.warm_start);
  visit("adp", "holdout_fraction", a.holdout_fraction);
  visit("adp", "refine_w_e", a.refine_w_e);
  visit("adp", "clamp_nonnegative", a.clamp_nonnegative);
  visit("adp", "target_log_scale_g", a.target_log_scale_g);
  visit("adp", "seed", a.seed);
  visit("adp", "rollout_candidates", a.rollout_candidates);
  visit("adp", "fortify_with_fixed_demand", a.fortify_with_fixed_demand);
  visit("adp", "focus_passes", a.focus_passes);
  visit("adp", "focus_fraction", a.focus_fraction);
  visit("adp", "focus_half_width_dx_m", a.focus_half_width_dx_m);
  visit("adp", "focus_half_width_dv_mps", a.focus_half_width_dv_mps);
  visit("adp", "focus_half_width_soc", a.focus_half_width_soc);
  visit("adp", "ensemble_size", a.ensemble_size);
  visit("adp", "exact_tail_steps", a.exact_tail_steps);
  visit("adp", "fit_kernel", a.fit_kernel);

  visit("fuel_comp", "kappa_g_per_unit_soc", c.fuel_comp.kappa_g_per_unit_soc);
  visit("fuel_comp", "in_objective", c.fuel_comp.in_objective);
}

std::string FullKey(const std::string& section, const std::string& key) {
  return section.empty() ? key : section + "." + key;
}

std::string TypeName(toml::node_type type) {
  switch (type) {
    case toml::node_type::none:
      return "nothing";
    case toml::node_type::table:
      return "a table";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a floating-point number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::date:
      return "a date";
    case toml::node_type::time:
      return "a time";
    case toml::node_type::date_time:
      return "a date-time";
  }
  return "an unknown type";
}

// "<source>:<line>:<column>" (or just "<source>" when toml++ has no position).
std::string Where(const std::string& source, const toml::source_region& region) {
  if (region.begin.line == 0) return source;
  return source + ":" + std::to_string(region.begin.line) + ":" +
         std::to_string(region.begin.column);
}

// Reads TOML nodes into config fields; every failure is a LoadError naming key and position.
class FieldReader {
 public:
  explicit FieldReader(const std::string& source) : source_(source) {}

  [[noreturn]] void WrongType(const toml::node& node, const std::string& key,
                              const std::string& expected) const {
    throw LoadError(Where(source_, node.source()) + ": " + key + ": expected " + expected +
                    ", got " + TypeName(node.type()));
  }

  double Number(const toml::node& node, const std::string& key,
                const std::string& expected = "a number (floating-point or integer)") const {
    if (const auto* f = node.as_floating_point()) return f->get();
    if (const auto* i = node.as_integer()) return static_cast<double>(i->get());
    WrongType(node, key, expected);
  }

  int Int(const toml::node& node, const std::string& key) const {
    const auto* i = node.as_integer();
    if (i == nullptr) WrongType(node, key, "an integer");
    const std::int64_t value = i->get();
    if (value < std::numeric_limits<int>::min() || value > std::numeric_limits<int>::max()) {
      throw LoadError(Where(source_, node.source()) + ": " + key + " = " + std::to_string(value) +
                      ": out of the range of a 32-bit integer");
    }
    return static_cast<int>(value);
  }

  void Read(const toml::node& node, const std::string& key, double* out) const {
    *out = Number(node, key);
  }
  void Read(const toml::node& node, const std::string& key, int* out) const {
    *out = Int(node, key);
  }
  void Read(const toml::node& node, const std::string& key, bool* out) const {
    const auto* b = node.as_boolean();
    if (b == nullptr) WrongType(node, key, "a boolean");
    *out = b->get();
  }
  void Read(const toml::node& node, const std::string& key, std::optional<double>* out) const {
    *out = Number(node, key);
  }
  void Read(const toml::node& node, const std::string& key, Interval* out) const {
    const std::string expected = "an array of 2 numbers [lo, hi]";
    const auto* array = node.as_array();
    if (array == nullptr) WrongType(node, key, expected);
    if (array->size() != 2) {
      throw LoadError(Where(source_, node.source()) + ": " + key + ": expected " + expected +
                      ", got an array of " + std::to_string(array->size()));
    }
    out->lo = Number((*array)[0], key + "[0]");
    out->hi = Number((*array)[1], key + "[1]");
  }
  void Read(const toml::node& node, const std::string& key, std::array<double, 3>* out) const {
    const std::string expected = "an array of 3 numbers [dx, dv, soc]";
    const auto* array = node.as_array();
    if (array == nullptr) WrongType(node, key, expected);
    if (array->size() != 3) {
      throw LoadError(Where(source_, node.source()) + ": " + key + ": expected " + expected +
                      ", got an array of " + std::to_string(array->size()));
    }
    for (std::size_t i = 0; i < 3; ++i) {
      (*out)[i] = Number((*array)[i], key + "[" + std::to_string(i) + "]");
    }
  }
  void Read(const toml::node& node, const std::string& key, std::vector<int>* out) const {
    const auto* array = node.as_array();
    if (array == nullptr) WrongType(node, key, "an array of integers");
    out->clear();
    for (std::size_t i = 0; i < array->size(); ++i) {
      out->push_back(Int((*array)[i], key + "[" + std::to_string(i) + "]"));
    }
  }
  void Read(const toml::node& node, const std::string& key, std::uint64_t* out) const {
    const std::string expected = "an integer >= 0 (or a string of decimal digits)";
    if (const auto* i = node.as_integer()) {
      if (i->get() < 0) {
        throw LoadError(Where(source_, node.source()) + ": " + key + " = " +
                        std::to_string(i->get()) + ": must be >= 0");
      }
      *out = static_cast<std::uint64_t>(i->get());
      return;
    }
    if (const auto* s = node.as_string()) {
      const std::string& text = s->get();
      const char* const end = text.data() + text.size();
      const auto result = std::from_chars(text.data(), end, *out);
      if (text.empty() || result.ec != std::errc() || result.ptr != end) {
        throw LoadError(Where(source_, node.source()) + ": " + key + " = \"" + text +
                        "\": expected " + expected);
      }
      return;
    }
    WrongType(node, key, expected);
  }

 private:
  const std::string& source_;
};

// Collects, per section, a setter for each key that writes into one config.
struct SetterCollector {
  const FieldReader* reader;
  std::map<std::string, std::map<std::string, std::function<void(const toml::node&)>>> sections;
  std::vector<std::string> section_order;

  template <typename Field>
  void operator()(const std::string& section, const std::string& key, Field& field) {
    if (sections.find(section) == sections.end()) section_order.push_back(section);
    const FieldReader* r = reader;
    const std::string full = FullKey(section, key);
    sections[section][key] = [r, full, &field](const toml::node& node) {
      r->Read(node, full, &field);
    };
  }
};

std::string KnownKeys(const std::map<std::string, std::function<void(const toml::node&)>>& keys,
                      bool sections_only, const std::vector<std::string>& section_order) {
  std::string out;
  if (sections_only) {
    for (const std::string& s : section_order) {
      if (!s.empty()) out += (out.empty() ? "" : ", ") + s;
    }
    return out;
  }
  for (const auto& [name, setter] : keys) out += (out.empty() ? "" : ", ") + name;
  return out;
}

std::string FormatDouble(double x) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), x);
  std::string text(buf, result.ptr);
  // TOML needs a '.' or an exponent to read a float (an integer would also load, but
  // "1350.0" says what the field is).
  if (text.find_first_of(".eEni") == std::string::npos) text += ".0";
  return text;
}

// Writes "key = value" lines, opening "[section]" headers as the section changes.
struct TomlWriter {
  std::ostringstream out;
  std::string current_section;

  void Begin(const std::string& section) {
    if (section == current_section) return;
    current_section = section;
    out << "\n[" << section << "]\n";
  }
  void operator()(const std::string& section, const std::string& key, double value) {
    Begin(section);
    out << key << " = " << FormatDouble(value) << "\n";
  }
  void operator()(const std::string& section, const std::string& key, int value) {
    Begin(section);
    out << key << " = " << value << "\n";
  }
  void operator()(const std::string& section, const std::string& key, bool value) {
    Begin(section);
    out << key << " = " << (value ? "true" : "false") << "\n";
  }
  void operator()(const std::string& section, const std::string& key, const Interval& value) {
    Begin(section);
    out << key << " = [" << FormatDouble(value.lo) << ", " << FormatDouble(value.hi) << "]\n";
  }
  void operator()(const std::string& section, const std::string& key,
                  const std::array<double, 3>& value) {
    Begin(section);
    out << key << " = [" << FormatDouble(value[0]) << ", " << FormatDouble(value[1]) << ", "
        << FormatDouble(value[2]) << "]\n";
  }
  void operator()(const std::string& section, const std::string& key,
                  const std::vector<int>& value) {
    Begin(section);
    out << key << " = [";
    for (std::size_t i = 0; i < value.size(); ++i) out << (i == 0 ? "" : ", ") << value[i];
    out << "]\n";
  }
  void operator()(const std::string& section, const std::string& key, std::uint64_t value) {
    Begin(section);
    if (value <= static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) {
      out << key << " = " << value << "\n";
    } else {
      out << key << " = \"" << value << "\"\n";
    }
  }
  void operator()(const std::string& section, const std::string& key,
                  const std::optional<double>& value) {
    Begin(section);
    if (value.has_value()) {
      out << key << " = " << FormatDouble(*value) << "\n";
    } else {
      out << "# " << key << " unset: fitted from runs (see FitKappa)\n";
    }
  }
};

// Fills a nested JSON object.
struct JsonWriter {
  nlohmann::json out = nlohmann::json::object();

  nlohmann::json& Slot(const std::string& section, const std::string& key) {
    return section.empty() ? out[key] : out[section][key];
  }
  void operator()(const std::string& section, const std::string& key, const Interval& value) {
    Slot(section, key) = nlohmann::json::array({value.lo, value.hi});
  }
  void operator()(const std::string& section, const std::string& key,
                  const std::optional<double>& value) {
    Slot(section, key) = value.has_value() ? nlohmann::json(*value) : nlohmann::json(nullptr);
  }
  template <typename Field>
  void operator()(const std::string& section, const std::string& key, const Field& value) {
    Slot(section, key) = value;
  }
};

// Throws a LoadError at the first byte >= 0x80 outside a TOML comment. The keys and values
// of a powerflex config are ASCII, and toml++ 3.3.0 (Debian 12) reaches a
// __builtin_unreachable() -- undefined behaviour -- when it classifies some non-ASCII code
// points as whitespace or not (marzer/tomlplusplus#190, #295; found here by
// fuzz/config_toml, reproducers in tests/fuzz/regressions/config_toml/). Comments are
// consumed without that check, so non-ASCII stays allowed there. The scan tracks TOML's four
// string forms so that '#' inside a string does not start a comment: a run of three or more
// quotes opens or closes a multi-line string (TOML allows up to two quotes of content right
// before the closing delimiter), "\\" escapes the next byte in basic strings, and single-line
// strings end at a line break.
void RejectNonAsciiOutsideComments(std::string_view text, const std::string& source) {
  enum class State { kNormal, kComment, kBasic, kMultiBasic, kLiteral, kMultiLiteral };
  State state = State::kNormal;
  std::size_t line = 1;
  std::size_t line_start = 0;
  std::size_t i = text.substr(0, 3) == "\xEF\xBB\xBF" ? 3 : 0;  // a UTF-8 byte-order mark
  auto run_of = [&](char quote) {
    std::size_t n = 0;
    while (i + n < text.size() && text[i + n] == quote) ++n;
    return n;
  };
  while (i < text.size()) {
    const char c = text[i];
    if (static_cast<unsigned char>(c) >= 0x80 && state != State::kComment) {
      throw LoadError(source + ":" + std::to_string(line) + ":" +
                      std::to_string(i - line_start + 1) +
                      ": non-ASCII character outside a comment (byte 0x" +
                      "0123456789ABCDEF"[static_cast<unsigned char>(c) >> 4] +
                      "0123456789ABCDEF"[static_cast<unsigned char>(c) & 0xF] +
                      "); keys and values of a powerflex config are ASCII");
    }
    if (c == '\n') {
      ++line;
      line_start = i + 1;
      if (state != State::kMultiBasic && state != State::kMultiLiteral) state = State::kNormal;
      ++i;
      continue;
    }
    switch (state) {
      case State::kNormal:
        if (c == '#') {
          state = State::kComment;
        } else if (c == '"' || c == '\'') {
          const std::size_t n = run_of(c);
          if (n >= 3) {
            state = c == '"' ? State::kMultiBasic : State::kMultiLiteral;
            i += 3;  // further quotes of the run are content
            continue;
          }
          if (n == 1) state = c == '"' ? State::kBasic : State::kLiteral;
          i += n;  // n == 2: an empty string
          continue;
        }
        break;
      case State::kComment:
        break;
      case State::kBasic:
      case State::kMultiBasic:
        if (c == '\\') {
          // Skip the backslash and an escaped ASCII byte; a line break or a non-ASCII byte is
          // left for the next iteration (line count, resp. the error).
          ++i;
          if (i < text.size() && text[i] != '\n' && static_cast<unsigned char>(text[i]) < 0x80) ++i;
          continue;
        }
        if (c == '"') {
          if (state == State::kBasic) {
            state = State::kNormal;
          } else {
            const std::size_t n = run_of('"');
            if (n >= 3) {
              state = State::kNormal;
              i += n;
              continue;
            }
            i += n;
            continue;
          }
        }
        break;
      case State::kLiteral:
        if (c == '\'') state = State::kNormal;
        break;
      case State::kMultiLiteral:
        if (c == '\'') {
          const std::size_t n = run_of('\'');
          if (n >= 3) state = State::kNormal;
          i += n;
          continue;
        }
        break;
    }
    ++i;
  }
}

}  // namespace

ProblemConfig ParseConfigToml(std::string_view text, const std::string& source_name) {
  RejectNonAsciiOutsideComments(text, source_name);
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    throw LoadError(Where(source_name, e.source()) +
                    ": TOML syntax error: " + std::string(e.description()));
  }

  ProblemConfig config;
  const FieldReader reader(source_name);
  SetterCollector setters{&reader, {}, {}};
  VisitFields(config, setters);
  const auto& top_keys = setters.sections.at("");

  for (auto&& [top_key, top_node] : root) {
    const std::string name(top_key.str());
    if (const auto it = top_keys.find(name); it != top_keys.end()) {
      it->second(top_node);
      continue;
    }
    const auto section = setters.sections.find(name);
    if (section == setters.sections.end() || name.empty()) {
      const bool is_table = top_node.is_table();
      throw LoadError(Where(source_name, top_key.source()) + ": unknown " +
                      (is_table ? "section [" + name + "]" : "key '" + name + "'") +
                      "; known sections: " + KnownKeys({}, true, setters.section_order) +
                      "; known top-level keys: " + KnownKeys(top_keys, false, {}));
    }
    const toml::table* table = top_node.as_table();
    if (table == nullptr) {
      reader.WrongType(top_node, name, "a table (section [" + name + "])");
    }
    for (auto&& [key, node] : *table) {
      const std::string key_name(key.str());
      const auto setter = section->second.find(key_name);
      if (setter == section->second.end()) {
        throw LoadError(Where(source_name, key.source()) + ": unknown key '" + name + "." +
                        key_name + "' in section [" + name +
                        "]; known keys: " + KnownKeys(section->second, false, {}));
      }
      setter->second(node);
    }
  }

  std::string error;
  if (!config.IsValid(&error)) throw LoadError(source_name + ": " + error);
  return config;
}

ProblemConfig LoadConfigToml(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw LoadError(path + ": cannot open file");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw LoadError(path + ": read error");
  return ParseConfigToml(text, path);
}

std::string ConfigToToml(const ProblemConfig& config) {
  TomlWriter writer;
  writer.out << "# powerflex problem configuration (written by powerflex::io::ConfigToToml)\n";
  VisitFields(config, writer);
  return writer.out.str();
}

nlohmann::json ConfigToJson(const ProblemConfig& config) {
  JsonWriter writer;
  VisitFields(config, writer);
  return writer.out;
}

}  // namespace powerflex::io
