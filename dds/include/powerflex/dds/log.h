#pragma once
// Fast DDS's own log output (the processes' structured logs are runtime/log.h), and the
// start of every service process.

namespace powerflex::dds {

/// Sends Fast DDS's own log (by default on stdout) to stderr, so stdout carries only a
/// process's results (the table, the --json lines). Call once, before the first participant.
void RouteFastDdsLogToStderr();

/// What every service process does before its first participant: RouteFastDdsLogToStderr and
/// runtime::InstallSignalHandlers.
void PrepareServiceProcess();

}  // namespace powerflex::dds
