// LoadDriveCycleCsv: the vendored cycles, resampling, and every error path (each message must
// name the file, the line and the problem).

#include "powerflex/io/cycle_loader.h"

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

// Field `column` of data line `row` (0-based, after the header) of a CSV file, read here
// independently of the loader.
double CsvValue(const std::string& path, int row, int column) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  for (int r = 0; r <= row; ++r) std::getline(in, line);
  std::stringstream fields(line);
  std::string field;
  for (int c = 0; c <= column; ++c) std::getline(fields, field, ',');
  return std::strtod(field.c_str(), nullptr);
}

class CycleLoaderTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::MakeTempDir("powerflex-cycle-loader"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& content) {
    return test::WriteFile(dir_, name, content);
  }

  // Loads `content` written as `name` and returns the LoadError message, with the file path
  // at its start (only there) replaced by "FILE".
  std::string ErrorFor(const std::string& name, const std::string& content,
                       const CycleLoadOptions& options = {}) {
    path_ = Write(name, content);
    const std::string msg = LoadErrorMessage([&] { LoadDriveCycleCsv(path_, options); });
    return msg.rfind(path_, 0) == 0 ? "FILE" + msg.substr(path_.size()) : msg;
  }

  std::string dir_;
  std::string path_;
};

TEST_F(CycleLoaderTest, Udds) {
  const std::string path = DataPath("cycle_udds.csv");
  const DriveCycle c = LoadDriveCycleCsv(path);
  EXPECT_EQ(c.name, "cycle_udds");
  ASSERT_EQ(c.speed_mps.size(), 1370u);  // data/PROVENANCE.md: 1370 rows, 1369 s
  EXPECT_EQ(c.Steps(), 1369);
  EXPECT_EQ(c.time_step_s, 1.0);
  EXPECT_EQ(c.speed_mps.front(), 0.0);
  EXPECT_EQ(c.speed_mps[100], CsvValue(path, 100, 1));
  EXPECT_EQ(c.speed_mps.back(), CsvValue(path, 1369, 1));
}

TEST_F(CycleLoaderTest, OtherVendoredCycles) {
  EXPECT_EQ(LoadDriveCycleCsv(DataPath("cycle_hwfet.csv")).speed_mps.size(), 766u);
  EXPECT_EQ(LoadDriveCycleCsv(DataPath("cycle_us06.csv")).speed_mps.size(), 601u);
  EXPECT_EQ(
      LoadDriveCycleCsv(DataPath("realworld_cmap_highway_4108468_1_20070625.csv")).speed_mps.size(),
      1412u);
}

TEST_F(CycleLoaderTest, NgsimPlatoonVehicle) {
  const std::string path = DataPath("ngsim_i80_platoon_lane1.csv");
  CycleLoadOptions options;
  options.vehicle = 0;
  const DriveCycle head = LoadDriveCycleCsv(path, options);
  EXPECT_EQ(head.name, "ngsim_i80_platoon_lane1#v0");
  ASSERT_EQ(head.speed_mps.size(), 240u);
  EXPECT_DOUBLE_EQ(head.time_step_s, 0.1);     // 10 Hz: not resampled unless asked
  EXPECT_EQ(head.speed_mps.front(), 11.6586);  // first v0_mps of the file
  EXPECT_EQ(head.speed_mps[239], CsvValue(path, 239, 1));

  options.vehicle = 3;
  const DriveCycle v3 = LoadDriveCycleCsv(path, options);
  EXPECT_EQ(v3.name, "ngsim_i80_platoon_lane1#v3");
  EXPECT_EQ(v3.speed_mps.front(), 10.668);  // first v3_mps of the file
  EXPECT_EQ(v3.speed_mps[57], CsvValue(path, 57, 4));
}

TEST_F(CycleLoaderTest, NgsimResampledToOneSecond) {
  const std::string path = DataPath("ngsim_i80_platoon_lane1.csv");
  CycleLoadOptions options;
  options.vehicle = 0;
  options.resample_dt_s = 1.0;
  const DriveCycle c = LoadDriveCycleCsv(path, options);
  EXPECT_EQ(c.time_step_s, 1.0);
  ASSERT_EQ(c.speed_mps.size(), 24u);  // t = 0..23 s of a 23.9 s file
  EXPECT_EQ(c.speed_mps[0], CsvValue(path, 0, 1));
  // t = 1 s and 23 s are samples 10 and 230 of the file: interpolation weight 1 (up to the
  // rounding of (t - t0) / dt).
  EXPECT_NEAR(c.speed_mps[1], CsvValue(path, 10, 1), 1e-12);
  EXPECT_NEAR(c.speed_mps[23], CsvValue(path, 230, 1), 1e-12);
}

TEST_F(CycleLoaderTest, ResampleHandMadeFile) {
  const std::string path = Write("three.csv", "time_s,speed_mps\n0,0\n1,2\n2,3\n");
  CycleLoadOptions options;
  options.resample_dt_s = 0.5;
  DriveCycle c = LoadDriveCycleCsv(path, options);
  EXPECT_EQ(c.time_step_s, 0.5);
  // t = 0, 0.5, 1, 1.5, 2 -> 0, 1, 2, 2.5, 3.
  ASSERT_EQ(c.speed_mps.size(), 5u);
  EXPECT_DOUBLE_EQ(c.speed_mps[0], 0.0);
  EXPECT_DOUBLE_EQ(c.speed_mps[1], 1.0);
  EXPECT_DOUBLE_EQ(c.speed_mps[2], 2.0);
  EXPECT_DOUBLE_EQ(c.speed_mps[3], 2.5);
  EXPECT_DOUBLE_EQ(c.speed_mps[4], 3.0);

  // t = 0, 0.8, 1.6 (2.4 > t_end is dropped) -> 0, 1.6, 2 + 0.6 * (3 - 2) = 2.6.
  options.resample_dt_s = 0.8;
  c = LoadDriveCycleCsv(path, options);
  ASSERT_EQ(c.speed_mps.size(), 3u);
  EXPECT_DOUBLE_EQ(c.speed_mps[0], 0.0);
  EXPECT_DOUBLE_EQ(c.speed_mps[1], 1.6);
  EXPECT_DOUBLE_EQ(c.speed_mps[2], 2.6);
}

TEST_F(CycleLoaderTest, ResampleOffsetStartTime) {
  // t0 = 10 s: the new grid starts at t0. t = 10, 12, 14 -> 4, 6, 8.
  const std::string path = Write("offset.csv", "time_s,speed_mps\n10,4\n13,7\n16,10\n");
  CycleLoadOptions options;
  options.resample_dt_s = 2.0;
  const DriveCycle c = LoadDriveCycleCsv(path, options);
  ASSERT_EQ(c.speed_mps.size(), 4u);  // 10, 12, 14, 16
  EXPECT_DOUBLE_EQ(c.speed_mps[1], 6.0);
  EXPECT_DOUBLE_EQ(c.speed_mps[3], 10.0);
}

TEST_F(CycleLoaderTest, ResampleBadStep) {
  const std::string content = "time_s,speed_mps\n0,0\n1,2\n2,3\n";
  CycleLoadOptions options;
  options.resample_dt_s = -1.0;
  std::string msg = ErrorFor("bad_dt.csv", content, options);
  EXPECT_THAT(msg, StartsWith("FILE: "));
  EXPECT_THAT(msg, HasSubstr("resample_dt_s = -1"));
  options.resample_dt_s = 3.0;
  msg = ErrorFor("long_dt.csv", content, options);
  EXPECT_THAT(msg, StartsWith("FILE: "));
  EXPECT_THAT(msg, HasSubstr("at least 2"));
}

TEST_F(CycleLoaderTest, WindowsLineEndingsAndTrailingBlankLines) {
  const std::string path =
      Write("crlf.csv", "time_s,speed_mps\r\n0,1.5\r\n1,2.5\r\n2,0\r\n\r\n\r\n");
  const DriveCycle c = LoadDriveCycleCsv(path);
  EXPECT_EQ(c.name, "crlf");
  EXPECT_EQ(c.speed_mps, (std::vector<double>{1.5, 2.5, 0.0}));
  EXPECT_EQ(c.time_step_s, 1.0);
}

TEST_F(CycleLoaderTest, NoFinalNewline) {
  const DriveCycle c = LoadDriveCycleCsv(Write("nonl.csv", "time_s,speed_mps\n0,1\n0.5,2"));
  EXPECT_EQ(c.speed_mps, (std::vector<double>{1.0, 2.0}));
  EXPECT_EQ(c.time_step_s, 0.5);
}

TEST_F(CycleLoaderTest, MissingFile) {
  const std::string path = dir_ + "/does_not_exist.csv";
  const std::string msg = LoadErrorMessage([&] { LoadDriveCycleCsv(path); });
  EXPECT_EQ(msg, path + ": cannot open file");
}

TEST_F(CycleLoaderTest, EmptyFile) {
  EXPECT_EQ(ErrorFor("empty.csv", ""), "FILE: file is empty");
  EXPECT_EQ(ErrorFor("blank.csv", "\n\r\n  \n"), "FILE: file is empty");
}

TEST_F(CycleLoaderTest, MissingHeader) {
  const std::string msg = ErrorFor("nohdr.csv", "0,1\n1,2\n");
  EXPECT_THAT(msg, StartsWith("FILE:1: missing header"));
  EXPECT_THAT(msg, HasSubstr("time_s,speed_mps"));
}

TEST_F(CycleLoaderTest, WrongHeader) {
  std::string msg = ErrorFor("wrong.csv", "time,speed\n0,1\n1,2\n");
  EXPECT_THAT(msg, StartsWith("FILE:1: wrong header 'time,speed'"));
  msg = ErrorFor("wrong2.csv", "time_s,speed_kmh\n0,1\n1,2\n");
  EXPECT_THAT(msg, StartsWith("FILE:1: wrong header 'time_s,speed_kmh'"));
}

TEST_F(CycleLoaderTest, WrongFieldCount) {
  const std::string msg = ErrorFor("fields.csv", "time_s,speed_mps\n0,1\n1,2,3\n2,1\n");
  EXPECT_EQ(msg, "FILE:3: expected 2 fields (time_s,speed_mps), got 3");
  EXPECT_THAT(ErrorFor("fields1.csv", "time_s,speed_mps\n0,1\n1\n"),
              StartsWith("FILE:3: expected 2 fields"));
}

TEST_F(CycleLoaderTest, NonNumericField) {
  EXPECT_EQ(ErrorFor("abc.csv", "time_s,speed_mps\n0,1\n1,abc\n"),
            "FILE:3: column 2 (speed_mps): 'abc' is not a number");
  // Strict: the whole field must parse.
  EXPECT_EQ(ErrorFor("trail.csv", "time_s,speed_mps\n0,1\n1,2.5x\n"),
            "FILE:3: column 2 (speed_mps): '2.5x' is not a number");
  EXPECT_EQ(ErrorFor("space.csv", "time_s,speed_mps\n0,1\n 1,2\n"),
            "FILE:3: column 1 (time_s): ' 1' is not a number");
  EXPECT_EQ(ErrorFor("emptyfield.csv", "time_s,speed_mps\n0,\n1,2\n"),
            "FILE:2: column 2 (speed_mps): '' is not a number");
}

TEST_F(CycleLoaderTest, NonFiniteValue) {
  EXPECT_EQ(ErrorFor("inf.csv", "time_s,speed_mps\n0,1\n1,inf\n"),
            "FILE:3: column 2 (speed_mps): 'inf' is not finite");
  EXPECT_EQ(ErrorFor("nan.csv", "time_s,speed_mps\n0,1\nnan,1\n"),
            "FILE:3: column 1 (time_s): 'nan' is not finite");
}

TEST_F(CycleLoaderTest, NegativeSpeed) {
  EXPECT_EQ(ErrorFor("neg.csv", "time_s,speed_mps\n0,1\n1,2\n2,-0.5\n"),
            "FILE:4: column 2 (speed_mps): speed -0.5 is negative");
}

TEST_F(CycleLoaderTest, NonMonotoneTime) {
  const std::string msg = ErrorFor("mono.csv", "time_s,speed_mps\n0,1\n1,1\n1,1\n");
  EXPECT_THAT(msg, StartsWith("FILE:4: time_s 1 is not greater than the previous time 1"));
  EXPECT_THAT(ErrorFor("back.csv", "time_s,speed_mps\n0,1\n1,1\n0.5,1\n"),
              StartsWith("FILE:4: time_s 0.5 is not greater"));
}

TEST_F(CycleLoaderTest, NonUniformTime) {
  const std::string msg = ErrorFor("gap.csv", "time_s,speed_mps\n0,1\n1,1\n2,1\n3.5,1\n");
  EXPECT_THAT(msg, StartsWith("FILE:5: non-uniform time: step 1.5 s"));
  EXPECT_THAT(msg, HasSubstr("expected 1 s"));
  // Within the 1e-6 relative tolerance: accepted.
  EXPECT_NO_THROW(
      LoadDriveCycleCsv(Write("jitter.csv", "time_s,speed_mps\n0,1\n1,1\n2.0000005,1\n")));
}

TEST_F(CycleLoaderTest, FewerThanTwoSamples) {
  EXPECT_EQ(ErrorFor("one.csv", "time_s,speed_mps\n0,1\n"),
            "FILE: 1 data row(s); a drive cycle needs at least 2 samples");
  EXPECT_THAT(ErrorFor("none.csv", "time_s,speed_mps\n"), HasSubstr("0 data row(s)"));
}

TEST_F(CycleLoaderTest, BlankLineInsideTheData) {
  EXPECT_EQ(ErrorFor("hole.csv", "time_s,speed_mps\n0,1\n\n1,2\n"),
            "FILE:3: blank line inside the data");
}

TEST_F(CycleLoaderTest, PlatoonNeedsVehicle) {
  const std::string path = DataPath("ngsim_i80_platoon_lane1.csv");
  const std::string msg = LoadErrorMessage([&] { LoadDriveCycleCsv(path); });
  EXPECT_THAT(msg, StartsWith(path + ": "));
  EXPECT_THAT(msg, HasSubstr("CycleLoadOptions::vehicle"));
  EXPECT_THAT(msg, HasSubstr("available vehicles 0, 1, 2, 3, 4"));
}

TEST_F(CycleLoaderTest, PlatoonVehicleOutOfRange) {
  const std::string path = DataPath("ngsim_i80_platoon_lane3.csv");
  for (int k : {5, -1}) {
    CycleLoadOptions options;
    options.vehicle = k;
    const std::string msg = LoadErrorMessage([&] { LoadDriveCycleCsv(path, options); });
    EXPECT_THAT(msg, StartsWith(path + ": "));
    EXPECT_THAT(msg, HasSubstr("no vehicle " + std::to_string(k)));
    EXPECT_THAT(msg, HasSubstr("available vehicles: 0, 1, 2, 3, 4"));
  }
}

TEST_F(CycleLoaderTest, PlainCycleWithVehicle) {
  CycleLoadOptions options;
  options.vehicle = 0;
  const std::string msg = ErrorFor("plain.csv", "time_s,speed_mps\n0,1\n1,2\n", options);
  EXPECT_THAT(msg, StartsWith("FILE: CycleLoadOptions::vehicle = 0"));
  EXPECT_THAT(msg, HasSubstr("plain cycle"));
}

TEST_F(CycleLoaderTest, PlatoonErrorsNameTheColumn) {
  CycleLoadOptions options;
  options.vehicle = 1;
  const std::string header = "time_s,v0_mps,v1_mps,a0_mps2\n";
  EXPECT_EQ(ErrorFor("p.csv", header + "0,1,2,0\n0.1,1,-2,0\n", options),
            "FILE:3: column 3 (v1_mps): speed -2 is negative");
  EXPECT_EQ(ErrorFor("q.csv", header + "0,1,2,0\n0.1,1,2\n", options),
            "FILE:3: expected 4 fields (time_s,v0_mps,v1_mps,a0_mps2), got 3");
  const DriveCycle c = LoadDriveCycleCsv(Write("ok.csv", header + "0,1,2,0\n0.1,1,3,0\n"), options);
  EXPECT_EQ(c.speed_mps, (std::vector<double>{2.0, 3.0}));
  EXPECT_EQ(c.name, "ok#v1");
}

}  // namespace
}  // namespace powerflex::io
