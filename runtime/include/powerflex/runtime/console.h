#pragma once
// Progress output shared by `powerflex solve`, the coordinator, the controller and the worker.
//
// Four modes (ChooseOutputMode):
//   terminal  stderr is a terminal: one status line rewritten in place ("\r...", at most 10
//             times a second); log lines are printed above it (Console::Line).
//   plain     stderr is not a terminal: one progress line every kPlainInterval_s per phase,
//             plus the first and the last of each phase.
//   quiet     --quiet: no progress, no results table; errors only.
//   json      --json: stdout carries one JSON object per line (progress events at most once a
//             second per phase plus the first and last of each phase, then the summary), for
//             scripts; nothing else is written to stdout. Combined with --quiet, stderr shows
//             errors only.
// JSON events (every line has "event" and "role"):
//   {"event": "progress", "role", "phase", "done", "total", "elapsed_s", "eta_s" (null while
//    unknown), "message"}
//   {"event": "status", "role", "state", ...}          (worker state changes)
//   {"event": "summary", "role", "exit_code", "summary": {...}}   (last line on success)
//   {"event": "error", "role", "exit_code", "message"}          (last line on failure)

#include <chrono>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <string>

#include <nlohmann/json.hpp>

namespace powerflex::runtime {

enum class OutputMode { kTerminal, kPlain, kQuiet, kJson };
const char* ToString(OutputMode mode);

/// kJson when json, else kQuiet when quiet, else kTerminal when stderr_is_tty, else kPlain.
OutputMode ChooseOutputMode(bool quiet, bool json, bool stderr_is_tty);
/// ChooseOutputMode with isatty(STDERR_FILENO).
OutputMode ChooseOutputMode(bool quiet, bool json);

/// Seconds left at this run's own rate: elapsed_s for done_here units of work (done in this
/// run; units resumed from checkpoints took none of its time), `remaining` units to go. NaN
/// before the first unit of this run.
double EtaSeconds(double elapsed_s, int done_here, int remaining);

/// One progress report: `done` of `total` units of `phase` ("reachable_sets", "dp", "adp",
/// "kappa", "training", "driving", ...). total 0: a phase without a count.
struct ProgressEvent {
  std::string phase;
  int done = 0;
  int total = 0;
  std::string message;  ///< human detail, may be empty
};

/// The process's stderr, shared by the progress status line and the log lines, so a log line
/// never lands in the middle of the status line. Thread-safe.
class Console {
 public:
  static Console& Get();
  /// Replaces the status line (terminal mode only; "\r<text>\033[K", no newline).
  void Status(const std::string& text);
  /// Ends the status line (a newline after it) so that later output starts on a line of its own.
  void EndStatus();
  /// Writes text and a newline to stderr; a status line that is shown is cleared first and
  /// drawn again below the text.
  void Line(const std::string& text);
  /// Writes text and a newline to stdout (the JSON events, the results table).
  void Out(const std::string& text);

 private:
  Console() = default;
  std::mutex mu_;
  std::string status_;
  bool shown_ = false;
};

/// Formats and throttles progress for one process in one OutputMode.
class Reporter {
 public:
  static constexpr double kTerminalInterval_s = 0.1;
  static constexpr double kPlainInterval_s = 5.0;
  static constexpr double kJsonInterval_s = 1.0;

  /// role: "solve", "experiment", "coordinator", "controller", "worker".
  Reporter(OutputMode mode, std::string role);

  OutputMode mode() const { return mode_; }
  /// Where plain-mode progress lines go (default: Console::Line), e.g. a process's logger.
  void set_plain_sink(std::function<void(const std::string&)> sink) {
    plain_sink_ = std::move(sink);
  }
  /// Human output (progress lines, notes, the results table) is wanted.
  bool human() const { return mode_ == OutputMode::kTerminal || mode_ == OutputMode::kPlain; }
  bool json() const { return mode_ == OutputMode::kJson; }

  /// A progress report; throttled per phase (see the mode descriptions above). A report with
  /// done == total, or of a new phase, always goes out.
  void Progress(const ProgressEvent& event);
  /// A human line (terminal and plain modes only).
  void Note(const std::string& text);
  /// A JSON event (json mode only): fields are added to {"event": event, "role": role}.
  void Event(const std::string& event, const nlohmann::json& fields);
  /// The final summary: json mode {"event": "summary", ...}; other modes end the status line.
  void Summary(const nlohmann::json& summary, int exit_code);
  /// A failure: always one line "<prefix>: <message>" on stderr; json mode also the event.
  void Error(const std::string& prefix, const std::string& message, int exit_code);

  /// "reachable sets: 12/60 [#####.....] 3.1 s, ~9 s left; detail" (the human form).
  static std::string FormatHuman(const ProgressEvent& event, double elapsed_s, double eta_s,
                                 bool bar);

 private:
  struct PhaseState {
    std::chrono::steady_clock::time_point start;
    std::chrono::steady_clock::time_point last_out;
    bool any_out = false;
    int start_done = 0;  ///< `done` at the phase's first event (a resumed job starts above 0)
  };
  OutputMode mode_;
  std::string role_;
  std::function<void(const std::string&)> plain_sink_;
  std::string last_phase_;
  std::map<std::string, PhaseState> phases_;
};

}  // namespace powerflex::runtime
