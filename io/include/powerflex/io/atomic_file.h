#pragma once
// Whole-file writes that a reader never sees torn: the text goes to "<path>.tmp" in the same
// directory, then rename(2) puts it in place, so a reader (or a process restarted after a
// crash) finds the old file or the new one, complete. One writer per path: a leftover
// "<path>.tmp" is a write that a crash interrupted, and a reader may delete it.

#include <string>

namespace powerflex::io {

enum class Durability {
  /// Atomic against readers and against a crash of the writing process: a health file, a
  /// summary that is rewritten anyway.
  kAtomic,
  /// Also against a crash of the machine: the file is fsync'ed before the rename and the
  /// directory after it (checkpoints, a suite's results), at the cost of two syncs.
  kDurable,
};

/// Writes text to path as described above. Throws std::runtime_error naming the path (or its
/// temporary) and the system error; the temporary is removed when the write fails.
void WriteFileAtomically(const std::string& path, const std::string& text,
                         Durability durability = Durability::kAtomic);

/// The temporary that WriteFileAtomically writes first: path + ".tmp".
std::string TemporaryPathOf(const std::string& path);

}  // namespace powerflex::io
