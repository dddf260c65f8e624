#include "powerflex/dds/log.h"

#include <memory>

#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/log/StdoutErrConsumer.hpp>

#include "powerflex/dds/node.h"
#include "powerflex/runtime/process.h"
#include "powerflex/runtime/signals.h"

namespace powerflex::dds {

void RouteFastDdsLogToStderr() {
  namespace fdds = eprosima::fastdds::dds;
  auto consumer = std::make_unique<fdds::StdoutErrConsumer>();
  consumer->stderr_threshold(fdds::Log::Kind::Info);  // every kind to stderr
  fdds::Log::ClearConsumers();
  fdds::Log::RegisterConsumer(std::move(consumer));
}

void PrepareServiceProcess() {
  RouteFastDdsLogToStderr();  // stdout: results and --json only
  runtime::InstallSignalHandlers();
  KeepParticipantsUntilExit();
  runtime::SetExitHook(ExitKeepingParticipants);
}

}  // namespace powerflex::dds
