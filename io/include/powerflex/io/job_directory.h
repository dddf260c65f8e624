#pragma once
// A distributed training job's directory (the coordinator's --job-dir), with what a restart
// needs to lose nothing:
//   steps/phi_<k>.json  one checkpoint per trained step, written durably (io/atomic_file.h)
//                       as the step is done; a restart resumes from them
//   fits.csv            one line per trained step, appended as it is done
//   reach.csv           R(k) sizes, k = 0 .. N
//   model_set.json      the whole set, once trained (the format of `powerflex solve`)
//   summary.json        the job's summary, last
// Every file but fits.csv is replaced whole (a reader never sees it torn); fits.csv keeps only
// complete lines on resume.

#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"

namespace powerflex::io {

/// A checkpoint that LoadCheckpoints set aside (renamed to <path>.corrupt).
struct RefusedCheckpoint {
  int step = 0;
  std::string why;  ///< "<path>: <reason>"
};

/// What LoadCheckpoints found.
struct ResumedSteps {
  int steps = 0;  ///< phi_{N-1} .. phi_{N-steps} loaded
  std::vector<RefusedCheckpoint> refused;
};

class JobDirectory {
 public:
  /// The job's directory (created with steps/ if needed; std::runtime_error naming the path
  /// when that fails). Checkpoints carry the two digests and are only loaded back with them.
  JobDirectory(std::string dir, std::string config_digest, std::string cycle_digest);

  const std::string& path() const { return dir_; }
  /// dir/steps/phi_<k>.json.
  std::string CheckpointPath(int k) const;

  /// Loads the checkpoints for k = N-1 down to the first missing or refused one (a refused
  /// file, torn or of another job, is renamed to .corrupt and reported), removes the
  /// checkpoints below that gap (they were made from a phi_{k+1} no longer on disk; the
  /// training is deterministic, so they come out the same when retrained) and leftover
  /// temporaries.
  ResumedSteps LoadCheckpoints(AdpModelSet* set) const;
  /// Writes phi_k of `set` as its checkpoint, durably.
  void SaveCheckpoint(const AdpModelSet& set, int k) const;

  /// Rewrites fits.csv with the header and the complete rows of the steps `resumed` holds and
  /// keeps it open: AppendFit adds one row per step, flushed.
  void OpenFits(const AdpModelSet& resumed);
  void AppendFit(const AdpStepReport& report);
  void CloseFits();

  void WriteReach(const std::vector<ReachReport>& reports) const;
  void WriteModelSet(const AdpModelSet& set) const;
  void WriteSummary(const nlohmann::json& summary) const;

 private:
  std::string dir_;
  std::string config_digest_;
  std::string cycle_digest_;
  std::ofstream fits_;
};

}  // namespace powerflex::io
