// ParseSuiteToml / LoadSuiteToml: a good file field by field, the shipped configs/suite.toml,
// and every kind of error naming the file, the line and the key.

#include "powerflex/io/suite_loader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "io_test_helpers.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::io {
namespace {

using ::powerflex::test::LoadErrorMessage;
using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr char kSource[] = "suite.toml";

// A valid suite; tests append to it or replace one line.
const std::string kHead =
    "seeds = [1, 2, 3]\n"             // line 1
    "quick_seeds = [2]\n"             // line 2
    "methods = [\"dp\", \"adp\"]\n";  // line 3
const std::string kWindow =
    "[[windows]]\n"                 // line 4
    "label = \"UDDS 190-250 s\"\n"  // line 5
    "file = \"cycle_udds.csv\"\n"   // line 6
    "from_s = 190\n"                // line 7
    "to_s = 250.5\n"                // line 8
    "quick = true\n";               // line 9
const std::string kNgsim =
    "[[windows]]\n"  // line 10
    "label = \"NGSIM\"\n"
    "file = \"ngsim_i80_platoon_lane1.csv\"\n"
    "vehicle = 3\n"
    "resample_dt_s = 1\n";

std::string ParseError(const std::string& text) {
  return LoadErrorMessage([&] { ParseSuiteToml(text, kSource); });
}

TEST(SuiteLoaderTest, GoodFileFieldByField) {
  const SuiteSpec s = ParseSuiteToml(kHead + kWindow + kNgsim, kSource);
  EXPECT_EQ(s.source, kSource);
  EXPECT_EQ(s.seeds, (std::vector<std::uint64_t>{1, 2, 3}));
  EXPECT_EQ(s.quick_seeds, (std::vector<std::uint64_t>{2}));
  EXPECT_EQ(s.methods, (std::vector<std::string>{"dp", "adp"}));
  ASSERT_EQ(s.windows.size(), 2u);
  const SuiteWindowSpec& u = s.windows[0];
  EXPECT_EQ(u.label, "UDDS 190-250 s");
  EXPECT_EQ(u.file, "cycle_udds.csv");
  EXPECT_FALSE(u.vehicle.has_value());
  EXPECT_FALSE(u.resample_dt_s.has_value());
  ASSERT_TRUE(u.from_s.has_value());
  EXPECT_EQ(*u.from_s, 190.0);  // an integer is accepted for a number
  ASSERT_TRUE(u.to_s.has_value());
  EXPECT_EQ(*u.to_s, 250.5);
  EXPECT_TRUE(u.quick);
  EXPECT_EQ(u.line, 4);
  const SuiteWindowSpec& n = s.windows[1];
  EXPECT_EQ(n.label, "NGSIM");
  ASSERT_TRUE(n.vehicle.has_value());
  EXPECT_EQ(*n.vehicle, 3);
  ASSERT_TRUE(n.resample_dt_s.has_value());
  EXPECT_EQ(*n.resample_dt_s, 1.0);
  EXPECT_FALSE(n.from_s.has_value());
  EXPECT_FALSE(n.to_s.has_value());
  EXPECT_FALSE(n.quick);  // the default
  EXPECT_EQ(n.line, 10);
}

TEST(SuiteLoaderTest, ShippedSuite) {
  const SuiteSpec s = LoadSuiteToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/suite.toml");
  EXPECT_GE(s.windows.size(), 18u);
  EXPECT_EQ(s.seeds, (std::vector<std::uint64_t>{1, 2, 3, 4, 5}));
  EXPECT_FALSE(s.quick_seeds.empty());
  int quick = 0;
  std::set<std::pair<std::string, int>> ngsim;
  for (const SuiteWindowSpec& w : s.windows) {
    quick += w.quick ? 1 : 0;
    if (w.vehicle) {
      ngsim.insert({w.file, *w.vehicle});
      ASSERT_TRUE(w.resample_dt_s.has_value()) << w.label;
      EXPECT_EQ(*w.resample_dt_s, 1.0) << w.label;
      EXPECT_FALSE(w.from_s || w.to_s) << w.label << ": NGSIM windows are whole files";
    } else {
      ASSERT_TRUE(w.from_s && w.to_s) << w.label;
      EXPECT_EQ(*w.to_s - *w.from_s, 60.0) << w.label;
    }
  }
  EXPECT_GE(quick, 2);
  EXPECT_LE(quick, 3);
  EXPECT_EQ(ngsim.size(), 10u) << "all ten NGSIM platoon vehicles";
}

// configs/suite_congested.toml is the NGSIM part of configs/suite.toml, window for window.
TEST(SuiteLoaderTest, CongestedSuiteIsTheNgsimPartOfTheSuite) {
  const std::string dir = std::string(POWERFLEX_SOURCE_DIR) + "/configs/";
  const SuiteSpec full = LoadSuiteToml(dir + "suite.toml");
  const SuiteSpec congested = LoadSuiteToml(dir + "suite_congested.toml");
  std::vector<const SuiteWindowSpec*> ngsim;
  for (const SuiteWindowSpec& w : full.windows) {
    if (w.vehicle) ngsim.push_back(&w);
  }
  ASSERT_EQ(congested.windows.size(), ngsim.size());
  for (std::size_t i = 0; i < ngsim.size(); ++i) {
    const SuiteWindowSpec& a = congested.windows[i];
    const SuiteWindowSpec& b = *ngsim[i];
    EXPECT_EQ(a.label, b.label);
    EXPECT_EQ(a.file, b.file) << a.label;
    EXPECT_EQ(a.vehicle, b.vehicle) << a.label;
    EXPECT_EQ(a.resample_dt_s, b.resample_dt_s) << a.label;
    EXPECT_EQ(a.from_s, b.from_s) << a.label;
    EXPECT_EQ(a.to_s, b.to_s) << a.label;
  }
  EXPECT_EQ(congested.seeds, full.seeds);
  EXPECT_EQ(congested.methods, full.methods);
}

TEST(SuiteLoaderTest, UnknownTopLevelKey) {
  const std::string msg = ParseError(kHead + "sedes = [1]\n" + kWindow);
  EXPECT_THAT(msg, StartsWith("suite.toml:4:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'sedes'"));
  EXPECT_THAT(msg, HasSubstr("known top-level keys: seeds, quick_seeds, methods, windows"));
}

TEST(SuiteLoaderTest, UnknownSection) {
  const std::string msg = ParseError(kHead + kWindow + "[gate]\nx = 1\n");
  EXPECT_THAT(msg, StartsWith("suite.toml:10:"));
  EXPECT_THAT(msg, HasSubstr("unknown section [gate]"));
}

TEST(SuiteLoaderTest, UnknownWindowKey) {
  const std::string msg = ParseError(kHead + kWindow + kNgsim + "vehicel = 2\n");
  EXPECT_THAT(msg, StartsWith("suite.toml:15:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'vehicel' in windows[1]"));
  EXPECT_THAT(msg, HasSubstr("known keys: label, file, vehicle"));
}

TEST(SuiteLoaderTest, BadWindows) {
  struct Case {
    std::string replace;  // a line of kWindow
    std::string with;
    std::string where;  // expected message start
    std::string what;   // expected in the message
  };
  const std::vector<Case> cases = {
      {"to_s = 250.5\n", "to_s = 100\n", "suite.toml:4: windows[0] (UDDS 190-250 s)",
       "to_s = 100 must be > from_s = 190"},
      {"from_s = 190\n", "from_s = -1\n", "suite.toml:7:", "windows[0].from_s: -1: must be >= 0"},
      {"to_s = 250.5\n", "to_s = \"250\"\n", "suite.toml:8:",
       "windows[0].to_s: expected a number (floating-point or integer), got a string"},
      {"to_s = 250.5\n", "to_s = nan\n", "suite.toml:8:", "windows[0].to_s: nan is not finite"},
      {"quick = true\n", "quick = 1\n",
       "suite.toml:9:", "windows[0].quick: expected a boolean, got an integer"},
      {"file = \"cycle_udds.csv\"\n", "file = \"../etc/passwd\"\n", "suite.toml:6:",
       "windows[0].file: \"../etc/passwd\": expected a file name inside the data directory"},
      {"file = \"cycle_udds.csv\"\n", "file = \"/data/cycle_udds.csv\"\n",
       "suite.toml:6:", "inside the data directory"},
      {"file = \"cycle_udds.csv\"\n", "", "suite.toml:4: windows[0] (UDDS 190-250 s)",
       "missing required key 'file'"},
      {"label = \"UDDS 190-250 s\"\n", "", "suite.toml:4: windows[0]",
       "missing required key 'label'"},
      {"label = \"UDDS 190-250 s\"\n", "label = \"\"\n",
       "suite.toml:5:", "windows[0].label: must not be empty"},
  };
  for (const Case& c : cases) {
    std::string window = kWindow;
    const std::size_t at = window.find(c.replace);
    ASSERT_NE(at, std::string::npos) << c.replace;
    window.replace(at, c.replace.size(), c.with);
    const std::string msg = ParseError(kHead + window);
    EXPECT_THAT(msg, StartsWith(c.where)) << c.with;
    EXPECT_THAT(msg, HasSubstr(c.what)) << c.with;
  }
  const std::string neg = ParseError(kHead +
                                     "[[windows]]\nlabel = \"a\"\nfile = \"b\"\n"
                                     "vehicle = -1\n");
  EXPECT_THAT(neg, StartsWith("suite.toml:7:"));
  EXPECT_THAT(neg, HasSubstr("windows[0].vehicle: -1: must be in 0..999999"));
}

TEST(SuiteLoaderTest, DuplicateLabel) {
  std::string second = kWindow;
  const std::string msg = ParseError(kHead + kWindow + second);
  EXPECT_THAT(msg, StartsWith("suite.toml:10: windows[1].label"));
  EXPECT_THAT(msg, HasSubstr("\"UDDS 190-250 s\" is used by an earlier window"));
}

TEST(SuiteLoaderTest, BadSeedsAndMethods) {
  auto with_head = [](const std::string& head) { return ParseError(head + kWindow); };
  EXPECT_THAT(with_head("seeds = []\nquick_seeds = [1]\nmethods = [\"dp\"]\n"),
              HasSubstr("suite.toml:1:9: seeds: must list at least one seed"));
  EXPECT_THAT(with_head("seeds = [1, -2]\nquick_seeds = [1]\nmethods = [\"dp\"]\n"),
              HasSubstr("seeds[1]: -2: must be >= 0"));
  EXPECT_THAT(with_head("seeds = [1, 1]\nquick_seeds = [1]\nmethods = [\"dp\"]\n"),
              HasSubstr("seeds[1]: 1 is listed twice"));
  EXPECT_THAT(with_head("seeds = [1, 2.5]\nquick_seeds = [1]\nmethods = [\"dp\"]\n"),
              HasSubstr("seeds[1]: expected an integer, got a floating-point number"));
  EXPECT_THAT(with_head("seeds = [1]\nquick_seeds = [3]\nmethods = [\"dp\"]\n"),
              HasSubstr("quick_seeds[0]: 3 is not in seeds"));
  const std::string unknown =
      with_head("seeds = [1]\nquick_seeds = [1]\nmethods = [\"dp\", \"mpc\"]\n");
  EXPECT_THAT(unknown, StartsWith("suite.toml:3:"));
  EXPECT_THAT(unknown, HasSubstr("methods[1]: unknown method \"mpc\"; known: dp, adp, ecms"));
  EXPECT_THAT(with_head("seeds = [1]\nquick_seeds = [1]\nmethods = [\"adp\", \"adp\"]\n"),
              HasSubstr("methods[1]: \"adp\" is listed twice"));
  EXPECT_THAT(with_head("seeds = [1]\nquick_seeds = [1]\nmethods = \"dp\"\n"),
              HasSubstr("methods: expected an array of method names, got a string"));
}

TEST(SuiteLoaderTest, MissingRequiredKeys) {
  EXPECT_EQ(ParseError("quick_seeds = [1]\nmethods = [\"dp\"]\n" + kWindow),
            "suite.toml: missing required key 'seeds'");
  EXPECT_EQ(ParseError("seeds = [1]\nmethods = [\"dp\"]\n" + kWindow),
            "suite.toml: missing required key 'quick_seeds'");
  EXPECT_EQ(ParseError("seeds = [1]\nquick_seeds = [1]\n" + kWindow),
            "suite.toml: missing required key 'methods'");
  EXPECT_THAT(ParseError(kHead), StartsWith("suite.toml: missing required key 'windows'"));
  EXPECT_EQ(ParseError(kHead + "windows = []\n"), "suite.toml: windows: no window");
}

TEST(SuiteLoaderTest, SyntaxErrorAndNonAscii) {
  EXPECT_THAT(ParseError(kHead + "[[windows]\n"), StartsWith("suite.toml:4:"));
  EXPECT_THAT(ParseError(kHead + "[[windows]\n"), HasSubstr("TOML syntax error"));
  const std::string msg = ParseError(kHead + "# caf\xC3\xA9\n" + kWindow);
  EXPECT_THAT(msg, StartsWith("suite.toml:4:6: non-ASCII character"));
}

TEST(SuiteLoaderTest, MissingFileNamesThePath) {
  const std::string dir = test::MakeTempDir("suite-loader");
  const std::string path = dir + "/no-such-suite.toml";
  EXPECT_EQ(LoadErrorMessage([&] { LoadSuiteToml(path); }), path + ": cannot open file");
  // A file on disk: messages start with its path.
  const std::string bad = test::WriteFile(dir, "bad.toml", kHead + kWindow + "x = 1\n");
  EXPECT_THAT(LoadErrorMessage([&] { LoadSuiteToml(bad); }), StartsWith(bad + ":10:"));
}

}  // namespace
}  // namespace powerflex::io
