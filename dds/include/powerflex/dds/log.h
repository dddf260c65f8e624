#pragma once
// Structured process logs: one line per event, with the role and the process id in each line.

#include <memory>
#include <string>

#include <spdlog/spdlog.h>

namespace powerflex::dds {

/// A stderr logger whose lines read "<time> <level> <role>[<id>] message". level: "debug",
/// "info", "warn", "error"; anything else throws std::invalid_argument.
std::shared_ptr<spdlog::logger> MakeLogger(const std::string& role, const std::string& id,
                                           const std::string& level = "info");

/// Counts dropped messages by reason and logs the first few of each reason (with the sender)
/// so a hostile peer cannot flood the log.
class DropCounter {
 public:
  explicit DropCounter(std::shared_ptr<spdlog::logger> log) : log_(std::move(log)) {}
  void Drop(const std::string& topic, const std::string& sender, const std::string& reason);
  std::uint64_t total() const { return total_; }

 private:
  std::shared_ptr<spdlog::logger> log_;
  std::uint64_t total_ = 0;
  std::uint64_t logged_ = 0;
};

}  // namespace powerflex::dds
