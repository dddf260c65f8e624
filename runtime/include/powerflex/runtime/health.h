#pragma once
// --health-file PATH: a process keeps rewriting PATH with one JSON object
//   {"role": "coordinator"|"worker"|"controller", "id": ..., "state": ..., "ready": true|false,
//    "updated_unix_s": <seconds since 1970, fractional>}
// (read by tools/health/check-health, the Kubernetes readiness probes and the compose health
// checks). Every write is atomic (io::WriteFileAtomically), so a reader sees the old or the new
// object, never a torn one.
//
// A thread rewrites the file every period_s while the process's main loop shows it is alive
// (Beat() or Set() within stall_s); a main loop that hangs for longer than stall_s stops the
// refresh, so the file goes stale, as it does when the process is killed. Stop() (or the
// destructor) writes the final object: state "stopped", ready false.

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

namespace powerflex::runtime {

/// The health object as one line of JSON (strings escaped per RFC 8259; bytes that are not
/// valid UTF-8 are replaced by U+FFFD).
std::string HealthJson(const std::string& role, const std::string& id, const std::string& state,
                       bool ready, double updated_unix_s);

struct HealthFileOptions {
  double period_s = 1.0;  ///< rewrite interval, s (> 0; check-health's default max age is 15)
  double stall_s = 30.0;  ///< no Beat()/Set() for this long: stop refreshing, s (> 0)
};

class HealthFile {
 public:
  /// An empty path disables it (every call is a no-op). Otherwise creates the parent directory
  /// if needed, writes {state "starting", ready false} and starts the refresh thread; throws
  /// std::invalid_argument naming --health-file and the path when that first write fails.
  HealthFile(std::string path, std::string role, std::string id,
             HealthFileOptions options = {});
  ~HealthFile();
  HealthFile(const HealthFile&) = delete;
  HealthFile& operator=(const HealthFile&) = delete;

  bool enabled() const { return !path_.empty(); }
  /// Sets the state; writes at once when state or ready changed. Counts as a Beat().
  void Set(const std::string& state, bool ready);
  /// The main loop is alive (cheap: one clock read under a mutex).
  void Beat();
  /// Final write (state "stopped", ready false) and end of the refresh thread; idempotent
  /// (only the first of several callers, even concurrent ones, joins and writes).
  void Stop();

  std::string state() const;
  bool ready() const;
  /// The last write error ("" when the last write succeeded).
  std::string last_error() const;

 private:
  void WriteLocked();
  void Loop();

  std::string path_;
  std::string role_;
  std::string id_;
  HealthFileOptions options_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::string state_ = "starting";
  bool ready_ = false;
  bool stop_ = false;
  bool stopped_ = false;
  std::chrono::steady_clock::time_point last_beat_;
  std::string last_error_;
  bool error_reported_ = false;
  bool report_errors_ = false;  ///< after the constructor's first write: print, not throw
  std::thread thread_;
};

}  // namespace powerflex::runtime
