#pragma once
// Structured process logs: one line per event, with the role and the process id in each line.

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>

namespace powerflex::runtime {

/// A stderr logger whose lines read "<time> <level> <role>[<id>] message". level: "debug",
/// "info", "warn", "error"; anything else throws std::invalid_argument.
std::shared_ptr<spdlog::logger> MakeLogger(const std::string& role, const std::string& id,
                                           const std::string& level = "info");

/// Counts dropped messages per topic and logs the first kLoggedPerTopic of each topic (what,
/// from which sender, why), so a hostile peer cannot flood the log.
class DropCounter {
 public:
  static constexpr std::uint64_t kLoggedPerTopic = 10;
  explicit DropCounter(std::shared_ptr<spdlog::logger> log) : log_(std::move(log)) {}
  void Drop(const std::string& topic, const std::string& sender, const std::string& reason);
  std::uint64_t total() const { return total_; }
  const std::map<std::string, std::uint64_t>& by_topic() const { return by_topic_; }
  /// "job 3, model 12" (topics in name order); "none" when nothing was dropped.
  std::string Describe() const;

 private:
  std::shared_ptr<spdlog::logger> log_;
  std::uint64_t total_ = 0;
  std::map<std::string, std::uint64_t> by_topic_;
};

}  // namespace powerflex::runtime
