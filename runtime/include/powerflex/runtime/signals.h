#pragma once
// Stopping a process: SIGINT and SIGTERM set a flag that every main loop polls (a DDS node's
// Wait() returns within 100 ms of it), so a process stops cleanly between two units of work.

namespace powerflex::runtime {

/// Installs the SIGINT / SIGTERM handlers (idempotent).
void InstallSignalHandlers();
/// A stop signal has arrived.
bool StopRequested();

}  // namespace powerflex::runtime
