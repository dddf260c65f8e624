#pragma once
// What every powerflex main does around its work: the exit code of each kind of failure, in
// one place, and the process's own resource figures.

#include <functional>
#include <string>

#include "powerflex/runtime/console.h"

namespace powerflex::runtime {

/// Runs body and returns its exit code; an exception from it becomes an exit code and one
/// report through `reporter` ("<program>: <message>" on stderr; in --json mode also the error
/// event): io::LoadError and std::invalid_argument (bad input: a file, a key, an option) give
/// kExitUsage, any other std::exception kExitFailure.
/// Then, if an exit hook is set, calls it with that code before returning it.
int RunMain(const std::string& program, Reporter& reporter, const std::function<int()>& body);

/// The function RunMain calls with the exit code once body has returned or failed (one per
/// process; a later call replaces it; empty: none). It may end the process itself with that
/// code: dds::PrepareServiceProcess sets one (dds/log.h).
void SetExitHook(std::function<void(int)> hook);

/// Peak resident set size of this process, bytes.
long long PeakRssBytes();
/// CPU time of this process so far (user + system, all threads), seconds.
double CpuSeconds();

}  // namespace powerflex::runtime
