#pragma once
// Loading drive cycles (speed plans) from CSV: the 1 Hz EPA/real-world files
// (`time_s,speed_mps`) and the 10 Hz NGSIM platoon files (`time_s,v0_mps..v4_mps,...`).

#include <optional>
#include <string>
#include <string_view>

#include "powerflex/core/drive_cycle.h"

namespace powerflex::io {

/// Options of LoadDriveCycleCsv.
struct CycleLoadOptions {
  /// NGSIM platoon files only (and required for them): the vehicle k whose column v<k>_mps is
  /// the speed plan (k = 0 is the platoon head). Setting it for a plain cycle is an error.
  std::optional<int> vehicle;
  /// Unset: the cycle keeps the file's own sample time (1 s for EPA cycles, 0.1 s for NGSIM).
  /// Set to d > 0 (s): the speeds are linearly interpolated onto t = t0 + k*d for every k with
  /// t <= t_end (t0, t_end: first and last time in the file); the tail shorter than d is
  /// dropped. Resampling happens only when asked for explicitly. At most 1e7 samples may
  /// result (more is a LoadError).
  std::optional<double> resample_dt_s;
};

/// Loads a drive cycle. The file must have the header `time_s,speed_mps`, or be an NGSIM
/// platoon file (first column time_s, speeds in v<k>_mps columns). Time must be finite and
/// strictly increasing with a uniform step (tolerance 1e-6 relative to the first step); the
/// speed finite and >= 0; at least 2 samples. Only the time and the selected speed column are
/// parsed as numbers in a platoon file (the other columns are counted, not read). "\r\n" line
/// endings and trailing blank lines are accepted. The name is the file stem, plus "#v<k>" for
/// a platoon vehicle. Throws LoadError naming the file, the line and the problem.
DriveCycle LoadDriveCycleCsv(const std::string& path, const CycleLoadOptions& options = {});

/// LoadDriveCycleCsv on CSV text already in memory: `source_name` takes the place of the
/// path (it starts every message and its stem is the cycle's name).
DriveCycle ParseDriveCycleCsv(std::string_view text, const std::string& source_name,
                              const CycleLoadOptions& options = {});

}  // namespace powerflex::io
