#pragma once
// The command-line options every powerflex process shares, with the same names and checks:
// --domain, --prefix, --qos, --log-level (AddNodeOptions) and --health-file, --quiet, --json,
// --options (AddProcessOptions); `powerflex` uses the same --quiet, --json and --options.

#include <CLI/CLI.hpp>
#include <string>

#include "powerflex/app/cli_common.h"
#include "powerflex/dds/node.h"

namespace powerflex::dds {

inline void AddNodeOptions(CLI::App& cli, NodeOptions* node, std::string* log_level) {
  cli.add_option("--domain", node->domain_id, "DDS domain id")
      ->check(CLI::Range(0, 232))
      ->capture_default_str();
  cli.add_option("--prefix", node->topic_prefix, "Topic prefix ([A-Za-z0-9._-], 1-64 chars)")
      ->capture_default_str();
  cli.add_option("--qos", node->profiles_file,
                 "Fast DDS XML profiles file (default: deploy/qos/powerflex_profiles.xml)");
  cli.add_option("--log-level", *log_level, "debug, info, warn or error")
      ->check(CLI::IsMember({"debug", "info", "warn", "error"}))
      ->capture_default_str();
}

/// The options of a service process beyond the DDS ones.
struct ProcessOptions {
  std::string health_file;        ///< --health-file; empty: none (dds/health.h)
  app::OutputOptions output;      ///< --quiet, --json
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
  app::AddOutputOptions(cli, &o->output);
  app::AddOptionsFile(cli);
}

}  // namespace powerflex::dds
