#include "powerflex/runtime/signals.h"

#include <atomic>
#include <csignal>

namespace powerflex::runtime {
namespace {

std::atomic<bool> g_stop{false};

extern "C" void powerflex_runtime_on_stop_signal(int) { g_stop.store(true); }

}  // namespace

void InstallSignalHandlers() {
  std::signal(SIGINT, powerflex_runtime_on_stop_signal);
  std::signal(SIGTERM, powerflex_runtime_on_stop_signal);
}

bool StopRequested() { return g_stop.load(); }

}  // namespace powerflex::runtime
