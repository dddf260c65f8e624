#include "powerflex/io/cycle_loader.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "csv.h"
#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

constexpr double kUniformTolerance = 1e-6;  // relative to the first time step
// At most this many samples after resampling (80 MB of speeds, 116 days at 1 s): a two-line
// file with a long time span must not make the loader allocate a lot (under the old bound of
// 1e8, "0,1 / 99999,2" with resample_dt_s = 1e-3 allocated 800 MB: libFuzzer's malloc limit,
// tests/fuzz/regressions/drive_cycle_csv/).
constexpr double kMaxResampledSamples = 1e7;

// k when `name` is "v<k>_mps" with k a plain decimal integer, else -1.
int PlatoonVehicleIndex(const std::string& name) {
  constexpr std::string_view kSuffix = "_mps";
  if (name.size() < 2 + kSuffix.size() || name[0] != 'v' ||
      name.compare(name.size() - kSuffix.size(), kSuffix.size(), kSuffix) != 0) {
    return -1;
  }
  const std::string digits = name.substr(1, name.size() - 1 - kSuffix.size());
  if (digits.empty() || digits.size() > 6) return -1;
  int k = 0;
  for (const char c : digits) {
    if (c < '0' || c > '9') return -1;
    k = 10 * k + (c - '0');
  }
  return k;
}

std::string ListVehicles(const std::vector<int>& vehicles) {
  std::string out;
  for (std::size_t i = 0; i < vehicles.size(); ++i) {
    out += (i == 0 ? "" : ", ") + std::to_string(vehicles[i]);
  }
  return out;
}

// Linear interpolation of (t0 + i*dt, v[i]) at t, t in [t0, t0 + (n-1)*dt].
double Interpolate(const std::vector<double>& v, double t0, double dt, double t) {
  const double x = (t - t0) / dt;
  const std::size_t last = v.size() - 1;
  std::size_t i = x <= 0.0 ? 0 : static_cast<std::size_t>(std::floor(x));
  if (i >= last) i = last - 1;
  const double frac = std::min(1.0, std::max(0.0, x - static_cast<double>(i)));
  return v[i] + frac * (v[i + 1] - v[i]);
}

}  // namespace

DriveCycle LoadDriveCycleCsv(const std::string& path, const CycleLoadOptions& options) {
  return ParseDriveCycleCsv(internal::ReadFileText(path), path, options);
}

DriveCycle ParseDriveCycleCsv(std::string_view text, const std::string& source_name,
                              const CycleLoadOptions& options) {
  using internal::FormatDouble;
  const std::string& path = source_name;
  const internal::CsvFile file = internal::ParseCsv(text, path);
  const std::string expected_header =
      "expected 'time_s,speed_mps' or an NGSIM platoon header 'time_s,v0_mps,...'";
  const std::string header_text = internal::JoinHeader(file.header);

  double probe = 0.0;
  if (internal::ParseDouble(file.header.front(), &probe)) {
    throw LoadError(
        path, 1,
        "missing header: the first line '" + header_text + "' is data; " + expected_header);
  }
  if (file.header.front() != "time_s") {
    throw LoadError(path, 1, "wrong header '" + header_text + "': " + expected_header);
  }

  std::size_t speed_column = 0;
  std::string name = std::filesystem::path(path).stem().string();
  if (file.header.size() == 2 && file.header[1] == "speed_mps") {
    if (options.vehicle.has_value()) {
      throw LoadError(path + ": CycleLoadOptions::vehicle = " + std::to_string(*options.vehicle) +
                      " was given, but this is a plain cycle (time_s,speed_mps) with no "
                      "platoon vehicles");
    }
    speed_column = 1;
  } else {
    std::vector<int> vehicles;
    std::vector<std::size_t> columns;
    for (std::size_t c = 1; c < file.header.size(); ++c) {
      const int k = PlatoonVehicleIndex(file.header[c]);
      if (k >= 0) {
        vehicles.push_back(k);
        columns.push_back(c);
      }
    }
    if (vehicles.empty()) {
      throw LoadError(path, 1, "wrong header '" + header_text + "': " + expected_header);
    }
    if (!options.vehicle.has_value()) {
      throw LoadError(path +
                      ": NGSIM platoon file: set CycleLoadOptions::vehicle to one of "
                      "the available vehicles " +
                      ListVehicles(vehicles));
    }
    for (std::size_t i = 0; i < vehicles.size(); ++i) {
      if (vehicles[i] == *options.vehicle) speed_column = columns[i];
    }
    if (speed_column == 0) {
      throw LoadError(path + ": NGSIM platoon file has no vehicle " +
                      std::to_string(*options.vehicle) + " (no column v" +
                      std::to_string(*options.vehicle) +
                      "_mps); available vehicles: " + ListVehicles(vehicles));
    }
    name += "#v" + std::to_string(*options.vehicle);
  }

  std::vector<double> speed;
  speed.reserve(file.rows.size());
  double t0 = 0.0;
  double dt = 0.0;
  double t_prev = 0.0;
  for (std::size_t r = 0; r < file.rows.size(); ++r) {
    const internal::CsvRow& row = file.rows[r];
    internal::CheckFieldCount(file, row);
    const double t = internal::FiniteField(file, row, 0);
    const double v = internal::FiniteField(file, row, speed_column);
    if (v < 0.0) {
      throw LoadError(path, row.line,
                      internal::ColumnName(file, speed_column) + ": speed " +
                          row.fields[speed_column] + " is negative");
    }
    if (r == 0) {
      t0 = t;
    } else {
      if (!(t > t_prev)) {
        throw LoadError(path, row.line,
                        "time_s " + row.fields[0] + " is not greater than the previous time " +
                            FormatDouble(t_prev) + " (line " +
                            std::to_string(file.rows[r - 1].line) + ")");
      }
      const double step = t - t_prev;
      if (r == 1) {
        dt = step;
      } else if (std::abs(step - dt) > kUniformTolerance * dt) {
        throw LoadError(path, row.line,
                        "non-uniform time: step " + FormatDouble(step) + " s from line " +
                            std::to_string(file.rows[r - 1].line) + ", expected " +
                            FormatDouble(dt) + " s (the first step)");
      }
    }
    t_prev = t;
    speed.push_back(v);
  }
  if (speed.size() < 2) {
    throw LoadError(path + ": " + std::to_string(speed.size()) +
                    " data row(s); a drive cycle needs at least 2 samples");
  }

  DriveCycle cycle;
  cycle.name = name;
  if (!options.resample_dt_s.has_value()) {
    cycle.time_step_s = dt;
    cycle.speed_mps = std::move(speed);
    return cycle;
  }
  const double d = *options.resample_dt_s;
  if (!std::isfinite(d) || !(d > 0.0)) {
    throw LoadError(path + ": CycleLoadOptions::resample_dt_s = " + FormatDouble(d) +
                    ": must be finite and > 0");
  }
  const double duration = t_prev - t0;
  if (!(duration / d <= kMaxResampledSamples)) {
    throw LoadError(path + ": CycleLoadOptions::resample_dt_s = " + FormatDouble(d) +
                    ": more than 1e7 samples over the cycle's " + FormatDouble(duration) + " s");
  }
  // A sample within 1e-9 d of t_end counts as t <= t_end (rounding of k*d).
  const auto count = static_cast<std::size_t>(std::floor(duration / d + 1e-9)) + 1;
  if (count < 2) {
    throw LoadError(path + ": resampling to " + FormatDouble(d) + " s leaves " +
                    std::to_string(count) + " sample(s) over the cycle's " +
                    FormatDouble(duration) + " s; a drive cycle needs at least 2");
  }
  cycle.time_step_s = d;
  cycle.speed_mps.resize(count);
  for (std::size_t k = 0; k < count; ++k) {
    cycle.speed_mps[k] = Interpolate(speed, t0, dt, t0 + static_cast<double>(k) * d);
  }
  return cycle;
}

}  // namespace powerflex::io
