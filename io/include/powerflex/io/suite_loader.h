#pragma once
// The benchmark suite of `powerflex experiment --suite FILE` (configs/suite.toml is the
// reference), loaded strictly like the problem config (config_loader.h).
//
// Layout (top level, then one [[windows]] table per drive-cycle window):
//   seeds = [1, 2, 3, 4, 5]      ADP seeds (adp.seed) of the full suite; integers >= 0, unique
//   quick_seeds = [1, 2]         the seeds of --quick; a non-empty subset of seeds
//   methods = ["dp", "adp", "ecms"]   which methods run, by name (unique; dp and adp run with
//                                fixed and flexible demand, ecms with fixed demand only)
//   [[windows]]
//   label = "UDDS 190-250 s"     required, unique, ASCII
//   file = "cycle_udds.csv"      required: a file inside the data directory (relative, no "..")
//   vehicle = 0                  optional: NGSIM platoon column v<k>_mps, integer >= 0
//   resample_dt_s = 1.0          optional: resample the cycle to this step, s, > 0
//   from_s = 190, to_s = 250     optional: the window, s; from_s >= 0, to_s > from_s
//   quick = true                 optional (default false): the window is part of --quick
// Every key is checked: an unknown key, a wrong type or an invalid value is a LoadError
// "<file>:<line>:<col>: <key>: <what>" (windows keys as "windows[i].<key>", i from 0).
// Whether the data file exists and the window fits the cycle is checked when the suite runs
// (the data directory is the runner's), before any run starts.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace powerflex::io {

/// One [[windows]] table.
struct SuiteWindowSpec {
  std::string label;                    ///< human name, unique in the suite
  std::string file;                     ///< file name inside the data directory
  std::optional<int> vehicle;           ///< NGSIM platoon column
  std::optional<double> resample_dt_s;  ///< resampling step, s
  std::optional<double> from_s;         ///< window start, s
  std::optional<double> to_s;           ///< window end, s
  bool quick = false;                   ///< part of --quick
  int line = 0;                         ///< line of its [[windows]] header (for messages)
};

/// A whole suite file.
struct SuiteSpec {
  std::string source;  ///< the path (or source name) it was loaded from
  std::vector<SuiteWindowSpec> windows;
  std::vector<std::uint64_t> seeds;
  std::vector<std::uint64_t> quick_seeds;
  std::vector<std::string> methods;
};

/// The method names a suite file may list.
const std::vector<std::string>& SuiteMethodNames();

/// Parses TOML text strictly (see the layout above). Throws LoadError whose message starts
/// with `source_name`.
SuiteSpec ParseSuiteToml(std::string_view text, const std::string& source_name);

/// Reads and parses the file at `path`. Throws LoadError, also when it cannot be read.
SuiteSpec LoadSuiteToml(const std::string& path);

}  // namespace powerflex::io
