// The topic catalogue: names, the task filter, the type objects, ids and the mode octet.
#include "powerflex/idl/conversion.h"

#include <cctype>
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

std::string DefaultJobId(const std::string& cycle_name, const std::string& mode) {
  std::string id;
  for (char c : cycle_name + "-" + mode) {
    const bool keep = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.' || c == '_';
    if (keep) {
      if (!(c == '-' && !id.empty() && id.back() == '-')) id += c;
    } else if (!id.empty() && id.back() != '-') {
      id += '-';
    }
  }
  return id.substr(0, 64);
}

}  // namespace powerflex::idl
