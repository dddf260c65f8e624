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
int RunMain(const std::string& program, Reporter& reporter, const std::function<int()>& body);

/// Peak resident set size of this process, bytes.
long long PeakRssBytes();
/// CPU time of this process so far (user + system, all threads), seconds.
double CpuSeconds();

}  // namespace powerflex::runtime
