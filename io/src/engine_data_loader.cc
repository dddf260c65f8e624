#include "powerflex/io/engine_data_loader.h"

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "csv.h"
#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

void ExpectHeader(const internal::CsvFile& file, const std::string& expected) {
  const std::string header = internal::JoinHeader(file.header);
  if (header == expected) return;
  double probe = 0.0;
  if (internal::ParseDouble(file.header.front(), &probe)) {
    throw LoadError(
        file.path, 1,
        "missing header: the first line '" + header + "' is data; expected '" + expected + "'");
  }
  throw LoadError(file.path, 1, "wrong header '" + header + "': expected '" + expected + "'");
}

void ParseFuelMap(std::string_view text, const std::string& path, EngineMapData* data) {
  using internal::FormatDouble;
  const internal::CsvFile file = internal::ParseCsv(text, path);
  ExpectHeader(file, "speed_rad_s,torque_Nm,fuel_g_s");
  std::size_t block_start_line = 0;  // first line of the current speed block
  std::size_t in_block = 0;          // rows of the current speed block so far
  bool torque_axis_done = false;     // the first block (which defines the torque axis) ended
  for (const internal::CsvRow& row : file.rows) {
    internal::CheckFieldCount(file, row);
    const double speed = internal::FiniteField(file, row, 0);
    const double torque = internal::FiniteField(file, row, 1);
    const double fuel = internal::FiniteField(file, row, 2);
    if (fuel < 0.0) {
      throw LoadError(path, row.line,
                      "column 3 (fuel_g_s): fuel rate " + row.fields[2] + " is negative");
    }
    if (data->speed_rad_s.empty() || speed != data->speed_rad_s.back()) {
      // A new speed block starts: the previous one must be complete.
      if (!data->speed_rad_s.empty()) {
        if (!(speed > data->speed_rad_s.back())) {
          throw LoadError(path, row.line,
                          "column 1 (speed_rad_s): speed " + row.fields[0] + " after " +
                              FormatDouble(data->speed_rad_s.back()) +
                              ": the map must be speed-major with increasing speeds");
        }
        if (torque_axis_done && in_block != data->torque_Nm.size()) {
          throw LoadError(path, row.line,
                          "not a full rectangular grid: the block of speed " +
                              FormatDouble(data->speed_rad_s.back()) + " (from line " +
                              std::to_string(block_start_line) + ") has " +
                              std::to_string(in_block) + " torques, expected " +
                              std::to_string(data->torque_Nm.size()));
        }
        torque_axis_done = true;
      }
      data->speed_rad_s.push_back(speed);
      block_start_line = row.line;
      in_block = 0;
    }
    if (!torque_axis_done) {
      if (!data->torque_Nm.empty() && !(torque > data->torque_Nm.back())) {
        throw LoadError(path, row.line,
                        "column 2 (torque_Nm): torque " + row.fields[1] + " after " +
                            FormatDouble(data->torque_Nm.back()) +
                            ": torques must increase within a speed block");
      }
      data->torque_Nm.push_back(torque);
    } else if (in_block >= data->torque_Nm.size()) {
      throw LoadError(path, row.line,
                      "not a full rectangular grid: the block of speed " + row.fields[0] +
                          " (from line " + std::to_string(block_start_line) +
                          ") has more than the " + std::to_string(data->torque_Nm.size()) +
                          " torques of the first block");
    } else if (torque != data->torque_Nm[in_block]) {
      throw LoadError(path, row.line,
                      "not a full rectangular grid: column 2 (torque_Nm): torque " + row.fields[1] +
                          " at speed " + row.fields[0] + ", expected " +
                          FormatDouble(data->torque_Nm[in_block]) + " (torque " +
                          std::to_string(in_block + 1) + " of the first block)");
    }
    data->fuel_g_s.push_back(fuel);
    ++in_block;
  }
  if (file.rows.empty()) throw LoadError(path + ": no data rows");
  if (torque_axis_done && in_block != data->torque_Nm.size()) {
    throw LoadError(path, file.rows.back().line,
                    "not a full rectangular grid: the last block (speed " +
                        FormatDouble(data->speed_rad_s.back()) + ", from line " +
                        std::to_string(block_start_line) + ") has " + std::to_string(in_block) +
                        " torques, expected " + std::to_string(data->torque_Nm.size()));
  }
  if (data->speed_rad_s.size() < 2 || data->torque_Nm.size() < 2) {
    throw LoadError(path + ": the grid has " + std::to_string(data->speed_rad_s.size()) +
                    " speed(s) x " + std::to_string(data->torque_Nm.size()) +
                    " torque(s); it needs at least 2 x 2");
  }
}

void ParseMaxTorque(std::string_view text, const std::string& path, EngineMapData* data) {
  const internal::CsvFile file = internal::ParseCsv(text, path);
  ExpectHeader(file, "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm");
  for (const internal::CsvRow& row : file.rows) {
    internal::CheckFieldCount(file, row);
    const double speed = internal::FiniteField(file, row, 0);
    const double max_torque = internal::FiniteField(file, row, 1);
    internal::FiniteField(file, row, 2);
    if (!data->full_load_speed_rad_s.empty() && !(speed > data->full_load_speed_rad_s.back())) {
      throw LoadError(path, row.line,
                      "column 1 (speed_rad_s): speed " + row.fields[0] + " after " +
                          internal::FormatDouble(data->full_load_speed_rad_s.back()) +
                          ": speeds must be strictly increasing");
    }
    if (!(max_torque > 0.0)) {
      throw LoadError(
          path, row.line,
          "column 2 (max_torque_Nm): full-load torque " + row.fields[1] + " must be > 0");
    }
    data->full_load_speed_rad_s.push_back(speed);
    data->full_load_torque_Nm.push_back(max_torque);
  }
  if (data->full_load_speed_rad_s.size() < 2) {
    throw LoadError(path + ": " + std::to_string(data->full_load_speed_rad_s.size()) +
                    " data row(s); the full-load curve needs at least 2");
  }
}

// EngineMapData::Validate, its message prefixed with both source names.
EngineMapData Validated(EngineMapData data, const std::string& fuel_map_csv,
                        const std::string& max_torque_csv) {
  try {
    data.Validate();
  } catch (const std::invalid_argument& e) {
    throw LoadError(fuel_map_csv + ", " + max_torque_csv + ": " + e.what());
  }
  return data;
}

}  // namespace

EngineMapData LoadEngineMapData(const std::string& fuel_map_csv,
                                const std::string& max_torque_csv) {
  // Read one file after the other, so a bad fuel map is reported before a missing curve.
  EngineMapData data;
  ParseFuelMap(internal::ReadFileText(fuel_map_csv), fuel_map_csv, &data);
  ParseMaxTorque(internal::ReadFileText(max_torque_csv), max_torque_csv, &data);
  return Validated(std::move(data), fuel_map_csv, max_torque_csv);
}

EngineMapData ParseEngineMapData(std::string_view fuel_map_text, const std::string& fuel_map_csv,
                                 std::string_view max_torque_text,
                                 const std::string& max_torque_csv) {
  EngineMapData data;
  ParseFuelMap(fuel_map_text, fuel_map_csv, &data);
  ParseMaxTorque(max_torque_text, max_torque_csv, &data);
  return Validated(std::move(data), fuel_map_csv, max_torque_csv);
}

}  // namespace powerflex::io
