#include "powerflex/io/suite_loader.h"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <set>
#include <sstream>

#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

// "<source>:<line>:<column>" (or just "<source>" when toml++ has no position).
std::string Where(const std::string& source, const toml::source_region& region) {
  if (region.begin.line == 0) return source;
  return source + ":" + std::to_string(region.begin.line) + ":" +
         std::to_string(region.begin.column);
}

std::string TypeName(const toml::node& node) {
  switch (node.type()) {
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
    default:
      return "a date or time";
  }
}

std::string Join(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

std::string FormatNumber(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

// Reads typed values; every failure is a LoadError naming the position and the key.
class Reader {
 public:
  explicit Reader(const std::string& source) : source_(source) {}

  [[noreturn]] void Fail(const toml::node& node, const std::string& key,
                         const std::string& what) const {
    throw LoadError(Where(source_, node.source()) + ": " + key + ": " + what);
  }
  [[noreturn]] void WrongType(const toml::node& node, const std::string& key,
                              const std::string& expected) const {
    Fail(node, key, "expected " + expected + ", got " + TypeName(node));
  }

  std::string String(const toml::node& node, const std::string& key) const {
    const auto* s = node.as_string();
    if (s == nullptr) WrongType(node, key, "a string");
    return s->get();
  }
  bool Bool(const toml::node& node, const std::string& key) const {
    const auto* b = node.as_boolean();
    if (b == nullptr) WrongType(node, key, "a boolean");
    return b->get();
  }
  double Number(const toml::node& node, const std::string& key) const {
    double value = 0.0;
    if (const auto* f = node.as_floating_point()) {
      value = f->get();
    } else if (const auto* i = node.as_integer()) {
      value = static_cast<double>(i->get());
    } else {
      WrongType(node, key, "a number (floating-point or integer)");
    }
    if (!std::isfinite(value)) Fail(node, key, FormatNumber(value) + " is not finite");
    return value;
  }
  std::int64_t Int(const toml::node& node, const std::string& key) const {
    const auto* i = node.as_integer();
    if (i == nullptr) WrongType(node, key, "an integer");
    return i->get();
  }
  const toml::array& Array(const toml::node& node, const std::string& key,
                           const std::string& expected) const {
    const auto* a = node.as_array();
    if (a == nullptr) WrongType(node, key, expected);
    return *a;
  }

  // A non-empty array of unique integers >= 0.
  std::vector<std::uint64_t> Seeds(const toml::node& node, const std::string& key) const {
    const toml::array& array = Array(node, key, "an array of integers >= 0");
    if (array.empty()) Fail(node, key, "must list at least one seed");
    std::vector<std::uint64_t> out;
    for (std::size_t i = 0; i < array.size(); ++i) {
      const std::string item = key + "[" + std::to_string(i) + "]";
      const std::int64_t v = Int(array[i], item);
      if (v < 0) Fail(array[i], item, std::to_string(v) + ": must be >= 0");
      const auto seed = static_cast<std::uint64_t>(v);
      if (std::find(out.begin(), out.end(), seed) != out.end()) {
        Fail(array[i], item, std::to_string(v) + " is listed twice");
      }
      out.push_back(seed);
    }
    return out;
  }

 private:
  const std::string& source_;
};

void RejectNonAscii(std::string_view text, const std::string& source) {
  // toml++ 3.3.0 (Debian 12) has undefined behaviour on some non-ASCII code points (see
  // config_loader.cc); a suite file is ASCII, comments included, so every such byte is refused.
  std::size_t line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      line_start = i + 1;
    } else if (static_cast<unsigned char>(text[i]) >= 0x80) {
      throw LoadError(source + ":" + std::to_string(line) + ":" +
                      std::to_string(i - line_start + 1) +
                      ": non-ASCII character; a suite file is ASCII (comments included)");
    }
  }
}

bool SafeRelativeFile(const std::string& file) {
  if (file.empty() || file.front() == '/') return false;
  std::size_t start = 0;
  while (start <= file.size()) {
    const std::size_t end = std::min(file.find('/', start), file.size());
    if (file.compare(start, end - start, "..") == 0 && end - start == 2) return false;
    start = end + 1;
  }
  return true;
}

SuiteWindowSpec ReadWindow(const Reader& r, const toml::node& node, std::size_t index,
                           const std::string& source) {
  const std::string name = "windows[" + std::to_string(index) + "]";
  const auto* table = node.as_table();
  if (table == nullptr) r.WrongType(node, name, "a table ([[windows]])");
  static const std::vector<std::string> kKeys = {"label",  "file", "vehicle", "resample_dt_s",
                                                 "from_s", "to_s", "quick"};
  SuiteWindowSpec w;
  w.line = static_cast<int>(node.source().begin.line);
  for (auto&& [k, value] : *table) {
    const std::string key(k.str());
    const std::string full = name + "." + key;
    if (key == "label") {
      w.label = r.String(value, full);
      if (w.label.empty()) r.Fail(value, full, "must not be empty");
    } else if (key == "file") {
      w.file = r.String(value, full);
      if (!SafeRelativeFile(w.file)) {
        r.Fail(value, full,
               "\"" + w.file +
                   "\": expected a file name inside the data directory (relative, "
                   "no '..')");
      }
    } else if (key == "vehicle") {
      const std::int64_t v = r.Int(value, full);
      if (v < 0 || v > 999999) r.Fail(value, full, std::to_string(v) + ": must be in 0..999999");
      w.vehicle = static_cast<int>(v);
    } else if (key == "resample_dt_s") {
      const double d = r.Number(value, full);
      if (!(d > 0.0)) r.Fail(value, full, FormatNumber(d) + ": must be > 0");
      w.resample_dt_s = d;
    } else if (key == "from_s") {
      const double t = r.Number(value, full);
      if (t < 0.0) r.Fail(value, full, FormatNumber(t) + ": must be >= 0");
      w.from_s = t;
    } else if (key == "to_s") {
      const double t = r.Number(value, full);
      if (!(t > 0.0)) r.Fail(value, full, FormatNumber(t) + ": must be > 0");
      w.to_s = t;
    } else if (key == "quick") {
      w.quick = r.Bool(value, full);
    } else {
      throw LoadError(Where(source, k.source()) + ": unknown key '" + key + "' in " + name +
                      " ([[windows]]); known keys: " + Join(kKeys));
    }
  }
  const std::string at = source + ":" + std::to_string(w.line) + ": " + name;
  if (w.label.empty()) throw LoadError(at + ": missing required key 'label'");
  if (w.file.empty()) throw LoadError(at + " (" + w.label + "): missing required key 'file'");
  if (w.from_s && w.to_s && !(*w.to_s > *w.from_s)) {
    throw LoadError(at + " (" + w.label + "): to_s = " + FormatNumber(*w.to_s) +
                    " must be > from_s = " + FormatNumber(*w.from_s));
  }
  return w;
}

}  // namespace

const std::vector<std::string>& SuiteMethodNames() {
  static const std::vector<std::string> kNames = {"dp", "adp", "ecms"};
  return kNames;
}

SuiteSpec ParseSuiteToml(std::string_view text, const std::string& source_name) {
  RejectNonAscii(text, source_name);
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    throw LoadError(Where(source_name, e.source()) +
                    ": TOML syntax error: " + std::string(e.description()));
  }
  static const std::vector<std::string> kTopKeys = {"seeds", "quick_seeds", "methods", "windows"};
  const Reader r(source_name);
  SuiteSpec spec;
  spec.source = source_name;
  const toml::node* quick_node = nullptr;
  bool have_seeds = false;
  bool have_quick = false;
  bool have_methods = false;
  bool have_windows = false;
  for (auto&& [k, value] : root) {
    const std::string key(k.str());
    if (key == "seeds") {
      spec.seeds = r.Seeds(value, key);
      have_seeds = true;
    } else if (key == "quick_seeds") {
      spec.quick_seeds = r.Seeds(value, key);
      quick_node = &value;
      have_quick = true;
    } else if (key == "methods") {
      const toml::array& array = r.Array(value, key, "an array of method names");
      if (array.empty()) r.Fail(value, key, "must list at least one method");
      for (std::size_t i = 0; i < array.size(); ++i) {
        const std::string item = key + "[" + std::to_string(i) + "]";
        const std::string m = r.String(array[i], item);
        const auto& known = SuiteMethodNames();
        if (std::find(known.begin(), known.end(), m) == known.end()) {
          r.Fail(array[i], item, "unknown method \"" + m + "\"; known: " + Join(known));
        }
        if (std::find(spec.methods.begin(), spec.methods.end(), m) != spec.methods.end()) {
          r.Fail(array[i], item, "\"" + m + "\" is listed twice");
        }
        spec.methods.push_back(m);
      }
      have_methods = true;
    } else if (key == "windows") {
      const toml::array& array = r.Array(value, key, "an array of tables ([[windows]])");
      for (std::size_t i = 0; i < array.size(); ++i) {
        spec.windows.push_back(ReadWindow(r, array[i], i, source_name));
      }
      have_windows = true;
    } else {
      throw LoadError(Where(source_name, k.source()) + ": unknown " +
                      (value.is_table() ? "section [" + key + "]" : "key '" + key + "'") +
                      "; known top-level keys: " + Join(kTopKeys) +
                      " (windows as [[windows]] tables)");
    }
  }
  for (const auto& [present, key] :
       {std::pair{have_seeds, "seeds"}, std::pair{have_quick, "quick_seeds"},
        std::pair{have_methods, "methods"}, std::pair{have_windows, "windows"}}) {
    if (!present) {
      throw LoadError(source_name + ": missing required key '" + key + "'" +
                      (std::string(key) == "windows" ? " (one [[windows]] table per window)" : ""));
    }
  }
  if (spec.windows.empty()) throw LoadError(source_name + ": windows: no window");
  for (std::size_t i = 0; i < spec.quick_seeds.size(); ++i) {
    if (std::find(spec.seeds.begin(), spec.seeds.end(), spec.quick_seeds[i]) == spec.seeds.end()) {
      r.Fail(*quick_node, "quick_seeds[" + std::to_string(i) + "]",
             std::to_string(spec.quick_seeds[i]) +
                 " is not in seeds (the quick run is a subset of the full one)");
    }
  }
  std::set<std::string> labels;
  for (std::size_t i = 0; i < spec.windows.size(); ++i) {
    if (!labels.insert(spec.windows[i].label).second) {
      throw LoadError(source_name + ":" + std::to_string(spec.windows[i].line) + ": windows[" +
                      std::to_string(i) + "].label: \"" + spec.windows[i].label +
                      "\" is used by an earlier window");
    }
  }
  return spec;
}

SuiteSpec LoadSuiteToml(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw LoadError(path + ": cannot open file");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw LoadError(path + ": read error");
  return ParseSuiteToml(text, path);
}

}  // namespace powerflex::io
