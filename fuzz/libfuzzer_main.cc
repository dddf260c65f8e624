// The libFuzzer entry point of one target (fuzz_<name>, built with POWERFLEX_FUZZ; the name
// comes from POWERFLEX_FUZZ_TARGET). The body is the shared one of targets.h: a LoadError is
// an accepted answer; any other exception, including an InvariantViolation, is a crash.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string_view>

#include "powerflex/fuzz/targets.h"

namespace {

const powerflex::fuzz::Target& ThisTarget() {
  static const powerflex::fuzz::Target* const target =
      powerflex::fuzz::FindTarget(POWERFLEX_FUZZ_TARGET);
  if (target == nullptr) {
    std::fprintf(stderr, "no fuzz target named %s\n", POWERFLEX_FUZZ_TARGET);
    std::abort();
  }
  return *target;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  try {
    ThisTarget().run(input);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_%s: uncaught exception: %s\n", POWERFLEX_FUZZ_TARGET, e.what());
    std::abort();
  }
  return 0;
}
