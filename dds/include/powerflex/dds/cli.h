#pragma once
// The command-line options every powerflex process shares, with the same names and checks:
// --domain, --prefix, --qos, --log-level.

#include <CLI/CLI.hpp>
#include <string>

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

}  // namespace powerflex::dds
