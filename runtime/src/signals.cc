#include "powerflex/runtime/signals.h"

#include <atomic>
#include <csignal>

namespace powerflex::runtime {
namespace {

std::atomic<bool> g_stop{false};

extern "C" void HandleStopSignal(int) { g_stop.store(true); }

}  // namespace

void InstallSignalHandlers() {
  std::signal(SIGINT, HandleStopSignal);
  std::signal(SIGTERM, HandleStopSignal);
}

bool StopRequested() { return g_stop.load(); }

}  // namespace powerflex::runtime
