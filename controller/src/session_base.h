#pragma once
// What both controller modes (the one-job Session, the online OnlineSession) hold of the
// process: the log, the drop counter, the reporter (a quiet one when none is given) and the
// health file's states and beats.

#include <memory>
#include <string>

#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/runtime/log.h"

namespace powerflex::controller {

class SessionBase {
 protected:
  SessionBase(const std::string& log_id, const std::string& log_level,
              runtime::Reporter* reporter, runtime::HealthFile* health)
      : log_(runtime::MakeLogger("controller", log_id, log_level)),
        drops_(log_),
        no_output_(runtime::OutputMode::kQuiet, "controller"),
        rep_(reporter != nullptr ? *reporter : no_output_),
        health_(health) {
    rep_.set_plain_sink([log = log_](const std::string& line) { log->info("{}", line); });
  }

  void Health(const char* state, bool ready) {
    if (health_ != nullptr) health_->Set(state, ready);
  }
  void Beat() {
    if (health_ != nullptr) health_->Beat();
  }
  /// The exit code 130, reported.
  int Stopped() {
    // What it dropped, as a worker's stop line says (a controller stopped mid-wait reports no
    // summary.json).
    log_->info("stopped before finishing: {} messages dropped ({})", drops_.total(),
               drops_.Describe());
    rep_.Event("error", {{"exit_code", 130}, {"message", "stopped by a signal before finishing"}});
    return 130;
  }

  std::shared_ptr<spdlog::logger> log_;
  runtime::DropCounter drops_;
  runtime::Reporter no_output_;
  runtime::Reporter& rep_;

 private:
  runtime::HealthFile* health_;
};

}  // namespace powerflex::controller
