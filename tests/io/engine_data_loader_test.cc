// LoadEngineMapData: the vendored Prius engine files and every error path.

#include "powerflex/io/engine_data_loader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "io_test_helpers.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::io {
namespace {

using ::powerflex::test::DataPath;
using ::powerflex::test::LoadErrorMessage;
using ::testing::HasSubstr;
using ::testing::StartsWith;

// All data rows of a CSV file as numbers, read here independently of the loader.
std::vector<std::vector<double>> ReadRows(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::stringstream fields(line);
    std::string field;
    rows.emplace_back();
    while (std::getline(fields, field, ','))
      rows.back().push_back(std::strtod(field.c_str(), nullptr));
  }
  return rows;
}

constexpr char kFuelHeader[] = "speed_rad_s,torque_Nm,fuel_g_s\n";
constexpr char kTorqueHeader[] = "speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm\n";
// A valid 2 x 2 map and a full-load curve covering it.
constexpr char kFuel2x2[] = "100,10,0.1\n100,20,0.2\n200,10,0.3\n200,20,0.4\n";
constexpr char kTorqueOk[] = "100,50,-40\n200,60,-40\n";

class EngineDataLoaderTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::MakeTempDir("powerflex-engine-loader"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Writes both files and returns the LoadError message of loading them.
  std::string ErrorFor(const std::string& fuel, const std::string& torque) {
    fuel_path_ = test::WriteFile(dir_, "fuel.csv", fuel);
    torque_path_ = test::WriteFile(dir_, "torque.csv", torque);
    const std::string msg = LoadErrorMessage([&] { LoadEngineMapData(fuel_path_, torque_path_); });
    // The path at the start of the message (only there) becomes "FUEL" or "TORQUE".
    if (msg.rfind(fuel_path_, 0) == 0) return "FUEL" + msg.substr(fuel_path_.size());
    if (msg.rfind(torque_path_, 0) == 0) return "TORQUE" + msg.substr(torque_path_.size());
    return msg;
  }
  std::string FuelError(const std::string& rows) {
    return ErrorFor(std::string(kFuelHeader) + rows, std::string(kTorqueHeader) + kTorqueOk);
  }
  std::string TorqueError(const std::string& rows) {
    return ErrorFor(std::string(kFuelHeader) + kFuel2x2, std::string(kTorqueHeader) + rows);
  }

  std::string dir_;
  std::string fuel_path_;
  std::string torque_path_;
};

TEST_F(EngineDataLoaderTest, VendoredPriusData) {
  const std::string fuel = DataPath("fc_prius_jpn_fuel_map.csv");
  const std::string torque = DataPath("fc_prius_jpn_max_torque.csv");
  const EngineMapData data = LoadEngineMapData(fuel, torque);
  // data/PROVENANCE.md: a 12 x 12 grid (144 rows) and a 12-point full-load curve.
  ASSERT_EQ(data.speed_rad_s.size(), 12u);
  ASSERT_EQ(data.torque_Nm.size(), 12u);
  ASSERT_EQ(data.fuel_g_s.size(), 144u);
  ASSERT_EQ(data.full_load_speed_rad_s.size(), 12u);
  ASSERT_EQ(data.full_load_torque_Nm.size(), 12u);

  const auto rows = ReadRows(fuel);
  ASSERT_EQ(rows.size(), 144u);
  for (std::size_t i = 0; i < 12; ++i) {
    for (std::size_t j = 0; j < 12; ++j) {
      const auto& row = rows[i * 12 + j];
      EXPECT_EQ(data.speed_rad_s[i], row[0]);
      EXPECT_EQ(data.torque_Nm[j], row[1]);
      EXPECT_EQ(data.fuel_g_s[i * 12 + j], row[2]) << i << ", " << j;
    }
  }
  EXPECT_EQ(data.fuel_g_s[1], 0.1984);  // 1000 rpm, 16.95 N*m: second line of the file
  const auto curve = ReadRows(torque);
  ASSERT_EQ(curve.size(), 12u);
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_EQ(data.full_load_speed_rad_s[i], curve[i][0]);
    EXPECT_EQ(data.full_load_torque_Nm[i], curve[i][1]);
  }
  EXPECT_EQ(data.full_load_torque_Nm.front(), 77.292);
}

TEST_F(EngineDataLoaderTest, SmallValidFilesWithCrLf) {
  const std::string fuel =
      test::WriteFile(dir_, "f.csv",
                      "speed_rad_s,torque_Nm,fuel_g_s\r\n100,10,0.1\r\n100,20,0.2\r\n"
                      "200,10,0.3\r\n200,20,0.4\r\n\r\n");
  const std::string torque =
      test::WriteFile(dir_, "t.csv", std::string(kTorqueHeader) + kTorqueOk + "\n");
  const EngineMapData data = LoadEngineMapData(fuel, torque);
  EXPECT_EQ(data.speed_rad_s, (std::vector<double>{100, 200}));
  EXPECT_EQ(data.torque_Nm, (std::vector<double>{10, 20}));
  EXPECT_EQ(data.fuel_g_s, (std::vector<double>{0.1, 0.2, 0.3, 0.4}));
  EXPECT_EQ(data.full_load_torque_Nm, (std::vector<double>{50, 60}));
}

TEST_F(EngineDataLoaderTest, MissingFiles) {
  const std::string torque = test::WriteFile(dir_, "t.csv", std::string(kTorqueHeader) + kTorqueOk);
  const std::string missing = dir_ + "/nope.csv";
  EXPECT_EQ(LoadErrorMessage([&] { LoadEngineMapData(missing, torque); }),
            missing + ": cannot open file");
  const std::string fuel = test::WriteFile(dir_, "f.csv", std::string(kFuelHeader) + kFuel2x2);
  EXPECT_EQ(LoadErrorMessage([&] { LoadEngineMapData(fuel, missing); }),
            missing + ": cannot open file");
}

TEST_F(EngineDataLoaderTest, EmptyFile) {
  EXPECT_EQ(ErrorFor("", std::string(kTorqueHeader) + kTorqueOk), "FUEL: file is empty");
  EXPECT_EQ(ErrorFor(std::string(kFuelHeader) + kFuel2x2, "\n"), "TORQUE: file is empty");
}

TEST_F(EngineDataLoaderTest, WrongOrMissingHeader) {
  EXPECT_THAT(ErrorFor("speed,torque,fuel\n" + std::string(kFuel2x2),
                       std::string(kTorqueHeader) + kTorqueOk),
              StartsWith("FUEL:1: wrong header 'speed,torque,fuel': expected "
                         "'speed_rad_s,torque_Nm,fuel_g_s'"));
  const std::string msg = ErrorFor(std::string(kFuelHeader) + kFuel2x2, kTorqueOk);
  EXPECT_THAT(msg, StartsWith("TORQUE:1: missing header"));
  EXPECT_THAT(msg, HasSubstr("speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm"));
}

TEST_F(EngineDataLoaderTest, WrongFieldCount) {
  EXPECT_EQ(FuelError("100,10,0.1\n100,20\n200,10,0.3\n200,20,0.4\n"),
            "FUEL:3: expected 3 fields (speed_rad_s,torque_Nm,fuel_g_s), got 2");
  EXPECT_THAT(TorqueError("100,50,-40,1\n200,60,-40\n"), StartsWith("TORQUE:2: expected 3 fields"));
}

TEST_F(EngineDataLoaderTest, NonNumericAndNonFinite) {
  EXPECT_EQ(FuelError("100,10,0.1\n100,20,x\n200,10,0.3\n200,20,0.4\n"),
            "FUEL:3: column 3 (fuel_g_s): 'x' is not a number");
  EXPECT_EQ(FuelError("100,10,0.1\n100,20,0.2\n200,nan,0.3\n200,20,0.4\n"),
            "FUEL:4: column 2 (torque_Nm): 'nan' is not finite");
  EXPECT_EQ(TorqueError("100,50,-40\n200,60,-40q\n"),
            "TORQUE:3: column 3 (closed_throttle_torque_Nm): '-40q' is not a number");
}

TEST_F(EngineDataLoaderTest, NegativeFuel) {
  EXPECT_EQ(FuelError("100,10,0.1\n100,20,-0.2\n200,10,0.3\n200,20,0.4\n"),
            "FUEL:3: column 3 (fuel_g_s): fuel rate -0.2 is negative");
}

TEST_F(EngineDataLoaderTest, SpeedsNotSpeedMajor) {
  const std::string msg = FuelError("100,10,0.1\n200,10,0.3\n100,20,0.2\n200,20,0.4\n");
  EXPECT_THAT(msg, StartsWith("FUEL:4: column 1 (speed_rad_s): speed 100 after 200"));
  EXPECT_THAT(msg, HasSubstr("speed-major"));
}

TEST_F(EngineDataLoaderTest, TorquesNotIncreasing) {
  EXPECT_THAT(FuelError("100,20,0.1\n100,10,0.2\n200,20,0.3\n200,10,0.4\n"),
              StartsWith("FUEL:3: column 2 (torque_Nm): torque 10 after 20"));
}

TEST_F(EngineDataLoaderTest, NotRectangular) {
  // Second block with a different torque.
  EXPECT_THAT(FuelError("100,10,0.1\n100,20,0.2\n200,10,0.3\n200,25,0.4\n"),
              StartsWith("FUEL:5: not a full rectangular grid: column 2 (torque_Nm): "
                         "torque 25 at speed 200, expected 20"));
  // Middle block too short.
  EXPECT_THAT(FuelError("100,10,0.1\n100,20,0.2\n200,10,0.3\n300,10,0.5\n300,20,0.6\n"),
              StartsWith("FUEL:5: not a full rectangular grid: the block of speed 200 "
                         "(from line 4) has 1 torques, expected 2"));
  // Last block too short.
  EXPECT_THAT(FuelError("100,10,0.1\n100,20,0.2\n200,10,0.3\n"),
              StartsWith("FUEL:4: not a full rectangular grid: the last block"));
  // A block too long.
  EXPECT_THAT(FuelError("100,10,0.1\n100,20,0.2\n200,10,0.3\n200,20,0.4\n200,30,0.5\n"),
              StartsWith("FUEL:6: not a full rectangular grid: the block of speed 200"));
}

TEST_F(EngineDataLoaderTest, GridTooSmall) {
  EXPECT_THAT(FuelError("100,10,0.1\n100,20,0.2\n"),
              StartsWith("FUEL: the grid has 1 speed(s) x 2 torque(s)"));
  EXPECT_THAT(FuelError(""), StartsWith("FUEL: no data rows"));
}

TEST_F(EngineDataLoaderTest, FullLoadCurveErrors) {
  EXPECT_THAT(TorqueError("200,50,-40\n100,60,-40\n"),
              StartsWith("TORQUE:3: column 1 (speed_rad_s): speed 100 after 200"));
  EXPECT_EQ(TorqueError("100,0,-40\n200,60,-40\n"),
            "TORQUE:2: column 2 (max_torque_Nm): full-load torque 0 must be > 0");
  EXPECT_THAT(TorqueError("100,50,-40\n"),
              StartsWith("TORQUE: 1 data row(s); the full-load curve needs at least 2"));
}

TEST_F(EngineDataLoaderTest, ValidateFailureNamesBothFiles) {
  // The full-load curve stops at 150 rad/s, short of the map's 200 rad/s.
  const std::string msg = TorqueError("100,50,-40\n150,60,-40\n");
  EXPECT_THAT(msg, StartsWith("FUEL, " + torque_path_ + ": "));
  EXPECT_THAT(msg, HasSubstr("cover"));
}

}  // namespace
}  // namespace powerflex::io
