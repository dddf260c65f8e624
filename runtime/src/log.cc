#include "powerflex/runtime/log.h"

#include <stdexcept>

#include <spdlog/sinks/base_sink.h>

#include "powerflex/runtime/console.h"

namespace powerflex::runtime {
namespace {

// stderr through Console, so a log line never lands inside a progress status line.
class ConsoleSink : public spdlog::sinks::base_sink<std::mutex> {
 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    spdlog::memory_buf_t buf;
    formatter_->format(msg, buf);
    std::string line(buf.data(), buf.size());
    while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
    Console::Get().Line(line);
  }
  void flush_() override {}
};

}  // namespace

std::shared_ptr<spdlog::logger> MakeLogger(const std::string& role, const std::string& id,
                                           const std::string& level) {
  auto sink = std::make_shared<ConsoleSink>();
  auto log = std::make_shared<spdlog::logger>(role + "[" + id + "]", sink);
  log->set_pattern("%Y-%m-%dT%H:%M:%S.%e %l %n %v");
  const spdlog::level::level_enum l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off") {
    throw std::invalid_argument("unknown log level '" + level + "' (debug, info, warn, error)");
  }
  log->set_level(l);
  log->flush_on(spdlog::level::info);
  return log;
}

void DropCounter::Drop(const std::string& topic, const std::string& sender,
                       const std::string& reason) {
  ++total_;
  const std::uint64_t n = ++by_topic_[topic];
  if (n <= kLoggedPerTopic) {
    log_->warn("dropped a {} message from {}: {}{}", topic, sender, reason,
               n == kLoggedPerTopic ? " (further drops on this topic are only counted)" : "");
  }
}

std::string DropCounter::Describe() const {
  if (by_topic_.empty()) return "none";
  std::string out;
  for (const auto& [topic, n] : by_topic_) {
    if (!out.empty()) out += ", ";
    out += topic + " " + std::to_string(n);
  }
  return out;
}

}  // namespace powerflex::runtime
