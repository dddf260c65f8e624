// The topic catalogue: names, the task filter, the type objects, ids and the mode octet.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include <mutex>

#include "powerflex/idl/powerflexTypeObject.h"
#include "checks.h"

namespace powerflex::idl {

std::string TopicName(const std::string& prefix, const char* name) {
  if (prefix.empty()) return name;
  if (prefix.back() == '/') return prefix + name;
  return prefix + "/" + name;
}

void RegisterTypeObjects() {
  // The generated function re-adds every object on each call and has no guard of its own.
  static std::once_flag once;
  std::call_once(once, [] { registerpowerflexTypes(); });
}

std::string TaskFilterParameter(const std::string& worker_id) { return "'" + worker_id + "'"; }

bool IsValidId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::uint8_t ModeToOctet(Mode mode) { return mode == Mode::kFixed ? 0 : 1; }

bool ModeFromOctet(std::uint8_t octet, Mode* mode) {
  if (octet == 0) {
    *mode = Mode::kFixed;
    return true;
  }
  if (octet == 1) {
    *mode = Mode::kFlexible;
    return true;
  }
  return false;
}

}  // namespace powerflex::idl
