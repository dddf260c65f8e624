#include "powerflex/runtime/process.h"

#include <sys/resource.h>

#include <exception>
#include <stdexcept>

#include "powerflex/io/errors.h"
#include "powerflex/runtime/cli.h"

namespace powerflex::runtime {

namespace {

std::function<void(int)>& ExitHook() {
  static std::function<void(int)> hook;
  return hook;
}

int RunBody(const std::string& program, Reporter& reporter, const std::function<int()>& body) {
  try {
    return body();
  } catch (const io::LoadError& e) {
    reporter.Error(program, e.what(), kExitUsage);
    return kExitUsage;
  } catch (const std::invalid_argument& e) {
    reporter.Error(program, e.what(), kExitUsage);
    return kExitUsage;
  } catch (const std::exception& e) {
    reporter.Error(program, e.what(), kExitFailure);
    return kExitFailure;
  }
}

}  // namespace

int RunMain(const std::string& program, Reporter& reporter, const std::function<int()>& body) {
  const int rc = RunBody(program, reporter, body);
  if (ExitHook()) ExitHook()(rc);
  return rc;
}

void SetExitHook(std::function<void(int)> hook) { ExitHook() = std::move(hook); }

long long PeakRssBytes() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<long long>(usage.ru_maxrss) * 1024LL;
}

double CpuSeconds() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
  };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

}  // namespace powerflex::runtime
