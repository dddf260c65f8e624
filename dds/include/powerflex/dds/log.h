#pragma once
// Fast DDS's own log output (the processes' structured logs are runtime/log.h), and the
// start of every service process.

namespace powerflex::dds {

/// Sends Fast DDS's own log (by default on stdout) to stderr, so stdout carries only a
/// process's results (the table, the --json lines). Call once, before the first participant.
void RouteFastDdsLogToStderr();

/// What every service process does before its first participant: RouteFastDdsLogToStderr,
/// runtime::InstallSignalHandlers, and KeepParticipantsUntilExit (node.h) with
/// ExitKeepingParticipants as runtime::RunMain's exit hook, so that the process's participants
/// leave the domain without a DISPOSE.
void PrepareServiceProcess();

}  // namespace powerflex::dds
