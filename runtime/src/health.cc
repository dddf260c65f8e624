#include "powerflex/runtime/health.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "powerflex/io/atomic_file.h"

namespace powerflex::runtime {
namespace {

double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

std::string HealthJson(const std::string& role, const std::string& id, const std::string& state,
                       bool ready, double updated_unix_s) {
  // Key order as documented (nlohmann::ordered_json keeps insertion order).
  nlohmann::ordered_json j;
  j["role"] = role;
  j["id"] = id;
  j["state"] = state;
  j["ready"] = ready;
  j["updated_unix_s"] = updated_unix_s;
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

HealthFile::HealthFile(std::string path, std::string role, std::string id,
                       HealthFileOptions options)
    : path_(std::move(path)), role_(std::move(role)), id_(std::move(id)), options_(options) {
  if (path_.empty()) return;
  if (!(options_.period_s > 0.0) || !(options_.stall_s > 0.0)) {
    throw std::invalid_argument("health file: period_s and stall_s must be > 0");
  }
  std::error_code ec;
  const std::filesystem::path parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  if (ec) {
    throw std::invalid_argument("--health-file " + path_ + ": cannot create its directory " +
                                parent.string() + ": " + ec.message());
  }
  std::lock_guard<std::mutex> lock(mu_);
  last_beat_ = std::chrono::steady_clock::now();
  WriteLocked();
  if (!last_error_.empty()) throw std::invalid_argument("--health-file " + last_error_);
  report_errors_ = true;  // from here on a failed write is printed, not thrown
  // Started under the lock: Loop() waits for it, so thread_ is assigned before anything reads
  // the members the lock guards.
  thread_ = std::thread([this] { Loop(); });
}

HealthFile::~HealthFile() { Stop(); }

void HealthFile::WriteLocked() {
  try {
    io::WriteFileAtomically(path_, HealthJson(role_, id_, state_, ready_, UnixNow()));
    last_error_.clear();
    error_reported_ = false;
  } catch (const std::exception& e) {
    last_error_ = e.what();
    if (!error_reported_ && report_errors_) {
      // Once per run of failures; the refresh goes on (the directory may come back).
      std::fprintf(stderr, "health file: %s\n", last_error_.c_str());
      error_reported_ = true;
    }
  }
}

void HealthFile::Loop() {
  std::unique_lock<std::mutex> lock(mu_);
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(options_.period_s));
  const auto stall = std::chrono::duration<double>(options_.stall_s);
  while (!stop_) {
    cv_.wait_for(lock, period, [this] { return stop_; });
    if (stop_) break;
    // A main loop silent for longer than stall_s is hung: let the file go stale.
    if (std::chrono::steady_clock::now() - last_beat_ <= stall) WriteLocked();
  }
}

void HealthFile::Set(const std::string& state, bool ready) {
  if (path_.empty()) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (stopped_) return;
  last_beat_ = std::chrono::steady_clock::now();
  if (state == state_ && ready == ready_) return;
  state_ = state;
  ready_ = ready;
  WriteLocked();
}

void HealthFile::Beat() {
  if (path_.empty()) return;
  std::lock_guard<std::mutex> lock(mu_);
  last_beat_ = std::chrono::steady_clock::now();
}

void HealthFile::Stop() {
  if (path_.empty()) return;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_) return;  // one caller joins and writes the final state; any other returns
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  state_ = "stopped";
  ready_ = false;
  stopped_ = true;
  WriteLocked();
}

std::string HealthFile::state() const {
  std::lock_guard<std::mutex> lock(mu_);
  return state_;
}

bool HealthFile::ready() const {
  std::lock_guard<std::mutex> lock(mu_);
  return ready_;
}

std::string HealthFile::last_error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return last_error_;
}

}  // namespace powerflex::runtime
