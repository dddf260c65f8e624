#include "powerflex/runtime/console.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>

namespace powerflex::runtime {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

const char* ToString(OutputMode mode) {
  switch (mode) {
    case OutputMode::kTerminal:
      return "terminal";
    case OutputMode::kPlain:
      return "plain";
    case OutputMode::kQuiet:
      return "quiet";
    case OutputMode::kJson:
      return "json";
  }
  return "?";
}

OutputMode ChooseOutputMode(bool quiet, bool json, bool stderr_is_tty) {
  if (json) return OutputMode::kJson;
  if (quiet) return OutputMode::kQuiet;
  return stderr_is_tty ? OutputMode::kTerminal : OutputMode::kPlain;
}

OutputMode ChooseOutputMode(bool quiet, bool json) {
  return ChooseOutputMode(quiet, json, ::isatty(STDERR_FILENO) == 1);
}

double EtaSeconds(double elapsed_s, int done_here, int remaining) {
  return done_here > 0 ? elapsed_s * remaining / done_here
                       : std::numeric_limits<double>::quiet_NaN();
}

Console& Console::Get() {
  static Console console;
  return console;
}

void Console::Status(const std::string& text) {
  std::lock_guard<std::mutex> lock(mu_);
  status_ = text;
  shown_ = true;
  std::fprintf(stderr, "\r%s\033[K", text.c_str());
  std::fflush(stderr);
}

void Console::EndStatus() {
  std::lock_guard<std::mutex> lock(mu_);
  if (shown_) std::fputc('\n', stderr);
  std::fflush(stderr);
  shown_ = false;
  status_.clear();
}

void Console::Line(const std::string& text) {
  std::lock_guard<std::mutex> lock(mu_);
  if (shown_) std::fputs("\r\033[K", stderr);
  std::fwrite(text.data(), 1, text.size(), stderr);
  std::fputc('\n', stderr);
  if (shown_) std::fprintf(stderr, "%s\033[K", status_.c_str());
  std::fflush(stderr);
}

void Console::Out(const std::string& text) {
  std::lock_guard<std::mutex> lock(mu_);
  std::fwrite(text.data(), 1, text.size(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

Reporter::Reporter(OutputMode mode, std::string role) : mode_(mode), role_(std::move(role)) {}

std::string Reporter::FormatHuman(const ProgressEvent& e, double elapsed_s, double eta_s,
                                  bool bar) {
  std::ostringstream os;
  std::string phase = e.phase;
  for (char& c : phase) {
    if (c == '_') c = ' ';
  }
  os << phase << ":";
  if (e.total <= 0) {
    if (!e.message.empty()) os << " " << e.message;
    return os.str();
  }
  {
    os << " " << e.done << "/" << e.total;
    if (bar) {
      constexpr int kWidth = 20;
      const int filled = std::clamp(e.done * kWidth / e.total, 0, kWidth);
      os << " [" << std::string(static_cast<std::size_t>(filled), '#')
         << std::string(static_cast<std::size_t>(kWidth - filled), '.') << "]";
    }
  }
  os << std::fixed << std::setprecision(1) << " " << elapsed_s << " s";
  if (std::isfinite(eta_s)) os << ", ~" << std::setprecision(0) << eta_s << " s left";
  if (!e.message.empty()) os << "; " << e.message;
  return os.str();
}

void Reporter::Progress(const ProgressEvent& e) {
  if (mode_ == OutputMode::kQuiet) return;
  const auto now = Clock::now();
  const bool new_phase = phases_.find(e.phase) == phases_.end();
  PhaseState& st = phases_[e.phase];
  if (new_phase) {
    st.start = now;
    st.start_done = e.done;
  }
  const double interval = mode_ == OutputMode::kTerminal ? kTerminalInterval_s
                          : mode_ == OutputMode::kPlain  ? kPlainInterval_s
                                                         : kJsonInterval_s;
  const bool last = e.total > 0 && e.done >= e.total;
  if (st.any_out && !last && e.phase == last_phase_ && Seconds(now - st.last_out) < interval) {
    return;
  }
  st.any_out = true;
  st.last_out = now;
  last_phase_ = e.phase;
  const double elapsed = Seconds(now - st.start);
  // The rate of this run: work done before the phase's first event (steps resumed from
  // checkpoints) took none of its time.
  const double eta = e.total > 0 ? EtaSeconds(elapsed, e.done - st.start_done, e.total - e.done)
                                  : std::numeric_limits<double>::quiet_NaN();
  switch (mode_) {
    case OutputMode::kTerminal:
      Console::Get().Status(FormatHuman(e, elapsed, eta, true));
      break;
    case OutputMode::kPlain:
      if (plain_sink_) {
        plain_sink_(FormatHuman(e, elapsed, eta, false));
      } else {
        Console::Get().Line(FormatHuman(e, elapsed, eta, false));
      }
      break;
    case OutputMode::kJson: {
      nlohmann::json j;
      j["phase"] = e.phase;
      j["done"] = e.done;
      j["total"] = e.total;
      j["elapsed_s"] = elapsed;
      j["eta_s"] = std::isfinite(eta) ? nlohmann::json(eta) : nlohmann::json(nullptr);
      j["message"] = e.message;
      Event("progress", j);
      break;
    }
    case OutputMode::kQuiet:
      break;
  }
}

void Reporter::Note(const std::string& text) {
  if (human()) Console::Get().Line(text);
}

void Reporter::Event(const std::string& event, const nlohmann::json& fields) {
  if (mode_ != OutputMode::kJson) return;
  nlohmann::json j = {{"event", event}, {"role", role_}};
  for (auto it = fields.begin(); it != fields.end(); ++it) j[it.key()] = it.value();
  // Invalid UTF-8 (e.g. in a file name) is replaced rather than thrown on.
  Console::Get().Out(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

void Reporter::Summary(const nlohmann::json& summary, int exit_code) {
  if (mode_ == OutputMode::kTerminal) Console::Get().EndStatus();
  Event("summary", {{"exit_code", exit_code}, {"summary", summary}});
}

void Reporter::Error(const std::string& prefix, const std::string& message, int exit_code) {
  if (mode_ == OutputMode::kTerminal) Console::Get().EndStatus();
  Console::Get().Line(prefix + ": " + message);
  Event("error", {{"exit_code", exit_code}, {"message", message}});
}

}  // namespace powerflex::runtime
