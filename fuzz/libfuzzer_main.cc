// The libFuzzer entry point of one target (fuzz_<name>, built with POWERFLEX_FUZZ; the name
// comes from POWERFLEX_FUZZ_TARGET, and POWERFLEX_FUZZ_MESSAGES marks a message target). The
// body is the shared one of targets.h or message_targets.h: a LoadError or a refused message
// is an accepted answer; any exception that escapes, an InvariantViolation included, is a
// crash.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string_view>

#include "powerflex/fuzz/targets.h"
#ifdef POWERFLEX_FUZZ_MESSAGES
#include "powerflex/fuzz/message_targets.h"
#endif

namespace {

const powerflex::fuzz::Target& ThisTarget() {
  static const powerflex::fuzz::Target* const target =
#ifdef POWERFLEX_FUZZ_MESSAGES
      powerflex::fuzz::FindMessageTarget(POWERFLEX_FUZZ_TARGET);
#else
      powerflex::fuzz::FindTarget(POWERFLEX_FUZZ_TARGET);
#endif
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
