#pragma once
// Command-line conventions shared by `powerflex` and the three service processes: the same
// option names for the same meaning, the options file, the exit codes in every --help. The DDS
// options (--domain, --prefix, --qos) are dds/cli.h's.

#include <CLI/CLI.hpp>

#include <string>

#include "powerflex/runtime/console.h"

namespace powerflex::runtime {

/// Exit codes of every powerflex program (each --help lists the ones it uses).
inline constexpr int kExitOk = 0;          ///< done
inline constexpr int kExitFailure = 1;     ///< a failure at run time (message on stderr)
inline constexpr int kExitUsage = 2;       ///< bad usage or input (the message names it)
inline constexpr int kExitInfeasible = 3;  ///< done, but no admissible control sequence
inline constexpr int kExitSuspended = 75;  ///< suspended for longer than the DDS lease
                                           ///< allows: start again (EX_TEMPFAIL; dds/node.h)
inline constexpr int kExitSignal = 130;    ///< stopped by SIGINT/SIGTERM before finishing

/// --quiet and --json (see console.h for what each mode prints).
struct OutputOptions {
  bool quiet = false;
  bool json = false;
  OutputMode Mode() const { return ChooseOutputMode(quiet, json); }
};

inline void AddOutputOptions(CLI::App& cli, OutputOptions* o) {
  cli.add_flag("--quiet", o->quiet, "Errors only: no progress, no logs below error, no table");
  cli.add_flag("--json", o->json,
               "One JSON object per line on stdout (progress events, then the summary)");
}

/// --options FILE: every long option also from a TOML file, `name = value` with the option's
/// long name without the dashes (`job-dir = "/var/lib/job"`, `quiet = true`). The command line
/// wins over the file; an unknown key is an error naming it.
inline void AddOptionsFile(CLI::App& cli) {
  cli.set_config("--options", "",
                 "Read options from this TOML file (keys: long option names without --); the "
                 "command line wins")
      ->check(CLI::ExistingFile);
  cli.allow_config_extras(CLI::config_extras_mode::error);
}

/// The exit-code paragraph of --help. extra: lines for codes beyond 0, 1, 2.
inline std::string ExitCodesFooter(const std::string& extra = "") {
  return "Exit codes: 0 done, 1 failure, 2 bad usage or input (the message names the option, "
         "file, line or key)" +
         extra + ".";
}

/// The footer's words for kExitSuspended, in the processes that take part in DDS.
inline constexpr const char* kExitSuspendedFooter =
    ", 75 suspended for longer than its DDS peers wait (start it again)";

/// --log-level: debug, info, warn or error.
inline void AddLogLevelOption(CLI::App& cli, std::string* log_level) {
  cli.add_option("--log-level", *log_level, "debug, info, warn or error")
      ->check(CLI::IsMember({"debug", "info", "warn", "error"}))
      ->capture_default_str();
}

/// The options of a service process beyond the DDS ones.
struct ProcessOptions {
  std::string health_file;  ///< --health-file; empty: none (health.h)
  OutputOptions output;     ///< --quiet, --json
  /// The spdlog level: "error" under --quiet, else log_level.
  std::string EffectiveLogLevel(const std::string& log_level) const {
    return output.quiet ? "error" : log_level;
  }
};

/// --health-file, --quiet, --json and --options FILE, the same in the three processes.
inline void AddProcessOptions(CLI::App& cli, ProcessOptions* o) {
  cli.add_option("--health-file", o->health_file,
                 "Keep rewriting this JSON file with role, id, state, ready, updated_unix_s "
                 "(for tools/health/check-health)");
  AddOutputOptions(cli, &o->output);
  AddOptionsFile(cli);
}

/// Parses argv; returns -1 to go on, else the exit code (0 after --help/--version, 2 after a
/// usage error, whose message CLI11 prints).
inline int ParseCommandLine(CLI::App& cli, int argc, char** argv) {
  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e) == 0 ? kExitOk : kExitUsage;
  }
  return -1;
}

}  // namespace powerflex::runtime
