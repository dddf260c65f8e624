#pragma once
// The one exception type of powerflex::io: bad user input in a file.

#include <cstddef>
#include <stdexcept>
#include <string>

namespace powerflex::io {

/// A file could not be loaded. The message always starts with the file path (or the source
/// name given to a parser), followed where it applies by ":<line>" (1-based) and, for a
/// column or key, its name: "data/udds.csv:17: column 2 (speed_mps): 'abc' is not a number".
class LoadError : public std::runtime_error {
 public:
  /// `message` must already start with the path.
  explicit LoadError(const std::string& message) : std::runtime_error(message) {}

  /// "<path>:<line>: <what>".
  LoadError(const std::string& path, std::size_t line, const std::string& what)
      : std::runtime_error(path + ":" + std::to_string(line) + ": " + what) {}
};

}  // namespace powerflex::io
