// core's layering (docs/architecture.md, section "## core"): every #include of a core header
// from a core file goes to the file's own layer or a lower one, the includes have no cycle,
// every core file's component has a layer, and core includes no other library's header. The
// layers are read from the document's numbered list, so the two cannot disagree.

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace powerflex {
namespace {

namespace fs = std::filesystem;

const std::string kSource = POWERFLEX_SOURCE_DIR;

// One quoted #include of a core file: the including file (relative to the source root), its
// line, its component and the included path as written.
struct Include {
  std::string file;
  int line = 0;
  std::string component;
  std::string target;
};

// The layer of each component from the numbered list of docs/architecture.md's "## core"
// section: a line "3. Plant: `vehicle_model`, `terminal_penalty`, ..." puts those in layer 3.
std::map<std::string, int> LayersFromDoc(const std::string& path, std::string* error) {
  std::ifstream in(path);
  std::map<std::string, int> layers;
  if (!in) {
    *error = "cannot read " + path;
    return layers;
  }
  // Plain string parsing (no std::regex: GCC 12's -O1 sanitizer build warns inside it).
  bool in_core = false;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("## ", 0) == 0) {
      in_core = line == "## core";
      continue;
    }
    // "<digits>. " at the start of the line.
    std::size_t digits = 0;
    while (digits < line.size() && std::isdigit(static_cast<unsigned char>(line[digits]))) {
      ++digits;
    }
    if (!in_core || digits == 0 || line.compare(digits, 2, ". ") != 0) continue;
    const int layer = std::stoi(line.substr(0, digits));
    // Every `name` of [a-z_0-9] on the line.
    for (std::size_t open = line.find('`'); open != std::string::npos;) {
      const std::size_t close = line.find('`', open + 1);
      if (close == std::string::npos) break;
      const std::string component = line.substr(open + 1, close - open - 1);
      const bool plain = !component.empty() &&
                         std::all_of(component.begin(), component.end(), [](char c) {
                           return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
                         });
      if (plain && !layers.emplace(component, layer).second) {
        *error = component + " is listed twice in " + path;
      }
      open = line.find('`', close + 1);
    }
  }
  if (layers.empty()) *error = "no numbered layer list under \"## core\" in " + path;
  return layers;
}

// Every quoted #include of core's headers and sources.
std::vector<Include> CoreIncludes() {
  std::vector<Include> out;
  for (const char* dir : {"core/include/powerflex/core", "core/src"}) {
    for (const fs::directory_entry& e : fs::directory_iterator(kSource + "/" + dir)) {
      const fs::path& p = e.path();
      if (p.extension() != ".h" && p.extension() != ".cc") continue;
      std::ifstream in(p);
      std::string line;
      int n = 0;
      while (std::getline(in, line)) {
        ++n;
        // #include "TARGET" (spaces allowed around '#' and after "include").
        std::size_t i = line.find_first_not_of(" \t");
        if (i == std::string::npos || line[i] != '#') continue;
        i = line.find_first_not_of(" \t", i + 1);
        if (i == std::string::npos || line.compare(i, 7, "include") != 0) continue;
        i = line.find_first_not_of(" \t", i + 7);
        if (i == std::string::npos || line[i] != '"') continue;
        const std::size_t end = line.find('"', i + 1);
        if (end == std::string::npos) continue;
        out.push_back({std::string(dir) + "/" + p.filename().string(), n, p.stem().string(),
                       line.substr(i + 1, end - i - 1)});
      }
    }
  }
  return out;
}

// The component of an included path: "powerflex/core/NAME.h" or a private "NAME.h" of
// core/src; empty for anything else (another library's header).
std::string TargetComponent(const std::string& target) {
  const std::string core = "powerflex/core/";
  std::string file = target;
  if (target.rfind(core, 0) == 0) {
    file = target.substr(core.size());
  } else if (target.find('/') != std::string::npos) {
    return "";
  }
  if (file.find('/') != std::string::npos || file.size() < 3 ||
      file.compare(file.size() - 2, 2, ".h") != 0) {
    return "";
  }
  return file.substr(0, file.size() - 2);
}

// The includes that break the layering: to a higher layer, to an unlisted component, or out
// of core. One line each, naming the file, its line, both components and their layers.
std::vector<std::string> Violations(const std::vector<Include>& includes,
                                    const std::map<std::string, int>& layers) {
  std::vector<std::string> out;
  for (const Include& inc : includes) {
    std::ostringstream os;
    os << inc.file << ":" << inc.line << " includes \"" << inc.target << "\"";
    const auto from = layers.find(inc.component);
    const std::string target = TargetComponent(inc.target);
    if (target.empty()) {
      out.push_back(os.str() + ": not a core header (core depends on Eigen and OpenMP only)");
      continue;
    }
    const auto to = layers.find(target);
    if (from == layers.end() || to == layers.end()) {
      out.push_back(os.str() + ": " + (from == layers.end() ? inc.component : target) +
                    " has no layer in docs/architecture.md");
      continue;
    }
    if (to->second > from->second) {
      os << ": " << target << " (layer " << to->second << ") is above " << inc.component
         << " (layer " << from->second << ")";
      out.push_back(os.str());
    }
  }
  return out;
}

// A cycle among the components' includes ("a -> b -> a"), or empty.
std::string FindCycle(const std::vector<Include>& includes) {
  std::map<std::string, std::set<std::string>> edges;
  for (const Include& inc : includes) {
    const std::string to = TargetComponent(inc.target);
    if (!to.empty() && to != inc.component) edges[inc.component].insert(to);
  }
  std::map<std::string, int> state;  // 0 new, 1 on the path, 2 done
  std::vector<std::string> path;
  std::string cycle;
  std::function<bool(const std::string&)> visit = [&](const std::string& c) {
    state[c] = 1;
    path.push_back(c);
    for (const std::string& d : edges[c]) {
      if (state[d] == 1) {
        for (auto it = std::find(path.begin(), path.end(), d); it != path.end(); ++it) {
          cycle += *it + " -> ";
        }
        cycle += d;
        return true;
      }
      if (state[d] == 0 && visit(d)) return true;
    }
    path.pop_back();
    state[c] = 2;
    return false;
  };
  for (const auto& [c, unused] : edges) {
    if (state[c] == 0 && visit(c)) break;
  }
  return cycle;
}

class LayeringTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string error;
    layers_ = LayersFromDoc(kSource + "/docs/architecture.md", &error);
    ASSERT_TRUE(error.empty()) << error;
    includes_ = CoreIncludes();
  }
  std::map<std::string, int> layers_;
  std::vector<Include> includes_;
};

TEST_F(LayeringTest, NoIncludeRunsUpOrLeavesCore) {
  // The scan finds the includes at all (a guard against a path or pattern gone wrong).
  ASSERT_GT(includes_.size(), 50u);
  for (const std::string& v : Violations(includes_, layers_)) ADD_FAILURE() << v;
}

TEST_F(LayeringTest, NoIncludeCycle) { EXPECT_EQ(FindCycle(includes_), ""); }

TEST_F(LayeringTest, EveryCoreFileHasALayerAndEveryLayerEntryAFile) {
  std::set<std::string> components;
  for (const char* dir : {"core/include/powerflex/core", "core/src"}) {
    for (const fs::directory_entry& e : fs::directory_iterator(kSource + "/" + dir)) {
      const fs::path& p = e.path();
      if (p.extension() == ".h" || p.extension() == ".cc") components.insert(p.stem().string());
    }
  }
  for (const std::string& c : components) {
    EXPECT_EQ(layers_.count(c), 1u) << c << " has no layer in docs/architecture.md";
  }
  for (const auto& [c, layer] : layers_) {
    EXPECT_EQ(components.count(c), 1u) << c << " (layer " << layer << ") is no core file";
  }
}

// The checks themselves catch what they are for: an include that runs up, one out of core,
// one of an unlisted component, and a cycle.
TEST(LayeringCheckTest, FlagsUpwardIncludesAndCycles) {
  const std::map<std::string, int> layers = {{"mode", 2}, {"controller", 6}, {"adp", 8}};
  const std::vector<Include> up = {
      {"core/src/controller.cc", 9, "controller", "powerflex/core/adp.h"},
      {"core/src/controller.cc", 10, "controller", "powerflex/core/mode.h"},
      {"core/src/controller.cc", 11, "controller", "powerflex/io/config_loader.h"},
      {"core/src/controller.cc", 12, "controller", "powerflex/core/nowhere.h"}};
  const std::vector<std::string> v = Violations(up, layers);
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v[0],
            "core/src/controller.cc:9 includes \"powerflex/core/adp.h\": adp (layer 8) is above "
            "controller (layer 6)");
  EXPECT_NE(v[1].find("not a core header"), std::string::npos) << v[1];
  EXPECT_NE(v[2].find("nowhere has no layer"), std::string::npos) << v[2];
  const std::vector<Include> loop = {
      {"core/include/powerflex/core/adp.h", 1, "adp", "powerflex/core/controller.h"},
      {"core/include/powerflex/core/controller.h", 1, "controller", "powerflex/core/adp.h"}};
  EXPECT_EQ(FindCycle(loop), "adp -> controller -> adp");
  EXPECT_EQ(TargetComponent("cpu_features.h"), "cpu_features");
  EXPECT_EQ(TargetComponent("powerflex/core/mode.h"), "mode");
  EXPECT_EQ(TargetComponent("Eigen/Dense"), "");
}

}  // namespace
}  // namespace powerflex
