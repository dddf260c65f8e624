#pragma once
// SHA-256 digests (OpenSSL EVP) of bytes, configs and drive cycles: identify a job's inputs
// in checkpoints, outputs and reports.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"

namespace powerflex::io {

/// SHA-256 of `size` bytes at `data`, as 64 lowercase hex digits.
std::string Sha256Hex(const void* data, std::size_t size);

/// SHA-256 of the bytes of `text`, as 64 lowercase hex digits.
std::string Sha256Hex(std::string_view text);

/// Streaming SHA-256. Numbers are hashed as fixed-width little-endian bytes whatever the
/// host, so digests agree across machines.
class Sha256 {
 public:
  /// An empty message. Throws std::runtime_error if OpenSSL cannot set up SHA-256.
  Sha256();
  ~Sha256();
  /// Movable (the moved-from hasher must not be used again), not copyable.
  Sha256(Sha256&&) noexcept;
  Sha256& operator=(Sha256&&) noexcept;
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  /// Appends `size` raw bytes.
  void Update(const void* data, std::size_t size);
  /// Appends the bytes of `text` (no length, no terminator).
  void Update(std::string_view text);
  /// Appends the 8 bytes of the IEEE-754 binary64 value, little-endian.
  void Update(double value);
  /// Appends the 8 bytes of the two's-complement value, little-endian.
  void Update(std::int64_t value);

  /// The digest of everything appended so far, as 64 lowercase hex digits. Does not end the
  /// stream: more Update calls may follow and extend the same message.
  std::string HexDigest() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// SHA-256 of ConfigToJson(config).dump(): the canonical JSON (keys sorted, no whitespace,
/// numbers in shortest round-trip form). Any change of any config value changes it.
std::string ConfigDigest(const ProblemConfig& config);

/// SHA-256 over time_step_s and then every speed (each as 8 little-endian IEEE bytes, see
/// Sha256::Update(double)). The name is not hashed: it is for reports only.
std::string CycleDigest(const DriveCycle& cycle);

}  // namespace powerflex::io
