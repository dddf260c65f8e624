// The health-file writer (runtime/health.h): the exact object, JSON escaping, atomic replacement,
// the refresh and its stall rule, the final write. Times are only waited for, never asserted
// as durations.
#include "powerflex/runtime/health.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "test_util.h"

namespace powerflex::runtime {
namespace {

namespace fs = std::filesystem;

class HealthFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pf-health-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

// Polls until pred holds (bounded, so a broken writer fails instead of hanging).
template <class Pred>
bool WaitFor(Pred pred, int tries = 500) {
  for (int i = 0; i < tries; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return pred();
}

TEST(HealthJsonTest, ExactObjectInDocumentedOrder) {
  EXPECT_EQ(HealthJson("worker", "w1", "idle", true, 1700000000.5),
            "{\"role\":\"worker\",\"id\":\"w1\",\"state\":\"idle\",\"ready\":true,"
            "\"updated_unix_s\":1700000000.5}\n");
  EXPECT_EQ(HealthJson("controller", "j", "stopped", false, 2.0),
            "{\"role\":\"controller\",\"id\":\"j\",\"state\":\"stopped\",\"ready\":false,"
            "\"updated_unix_s\":2.0}\n");
}

TEST(HealthJsonTest, EscapesIdsPerRfc8259) {
  // Quote, backslash, newline, tab and a control character, written out by hand.
  const std::string id = std::string("a\"b\\c\nd\te") + '\x01';
  const std::string line = HealthJson("worker", id, "idle", true, 1.0);
  EXPECT_NE(line.find(R"("id":"a\"b\\c\nd\te\u0001")"), std::string::npos) << line;
  EXPECT_EQ(nlohmann::json::parse(line).at("id").get<std::string>(), id);
  // Not UTF-8: replaced by U+FFFD instead of producing an unparsable file.
  const std::string bad = HealthJson("worker", std::string("x\xff"), "idle", true, 1.0);
  EXPECT_EQ(nlohmann::json::parse(bad).at("id").get<std::string>(), "x\xef\xbf\xbd");
}

TEST_F(HealthFileTest, ReadersNeverSeeATornFile) {
  // A reader racing the writer always parses a complete object (rename is atomic).
  const fs::path p = dir_ / "h.json";
  HealthFile h(p.string(), "worker", std::string(200, 'w'), {0.001, 30.0});
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (int i = 0; i < 300; ++i) h.Set(i % 2 == 0 ? "working" : "idle", true);
    done = true;
  });
  int reads = 0;
  while (!done || reads < 300) {
    const nlohmann::json j = nlohmann::json::parse(test::ReadFile(p.string()));  // throws on a torn file
    ASSERT_EQ(j.at("id").get<std::string>().size(), 200u);
    ++reads;
  }
  writer.join();
}

TEST_F(HealthFileTest, StatesReadyAndTheFinalWrite) {
  const fs::path p = dir_ / "sub" / "h.json";  // the directory is created
  {
    HealthFile h(p.string(), "coordinator", "job-1");
    nlohmann::json j = nlohmann::json::parse(test::ReadFile(p.string()));
    EXPECT_EQ(j.at("role"), "coordinator");
    EXPECT_EQ(j.at("id"), "job-1");
    EXPECT_EQ(j.at("state"), "starting");
    EXPECT_EQ(j.at("ready"), false);
    const double now = std::chrono::duration<double>(
                           std::chrono::system_clock::now().time_since_epoch())
                           .count();
    EXPECT_LE(j.at("updated_unix_s").get<double>(), now);
    EXPECT_GT(j.at("updated_unix_s").get<double>(), now - 3600.0);
    h.Set("training", true);
    j = nlohmann::json::parse(test::ReadFile(p.string()));  // written at once on a change
    EXPECT_EQ(j.at("state"), "training");
    EXPECT_EQ(j.at("ready"), true);
  }  // destructor: final write
  const nlohmann::json j = nlohmann::json::parse(test::ReadFile(p.string()));
  EXPECT_EQ(j.at("state"), "stopped");
  EXPECT_EQ(j.at("ready"), false);
  EXPECT_EQ(j.at("id"), "job-1");
}

TEST_F(HealthFileTest, RefreshesWhileBeatingAndGoesStaleWhenTheLoopStalls) {
  const fs::path p = dir_ / "h.json";
  HealthFile h(p.string(), "worker", "w", {0.02, 0.3});
  h.Set("idle", true);
  auto stamp = [&] { return nlohmann::json::parse(test::ReadFile(p.string())).at("updated_unix_s").get<double>(); };
  // Beating: the stamp keeps advancing.
  const double t0 = stamp();
  ASSERT_TRUE(WaitFor([&] {
    h.Beat();
    return stamp() > t0;
  }));
  // No beat for longer than stall_s: refreshing stops, so the stamp stops advancing. Wait
  // until two reads 10 periods apart agree (bounded by WaitFor), which happens only once the
  // refresh has stopped.
  ASSERT_TRUE(WaitFor([&] {
    const double a = stamp();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    return stamp() == a;
  }, 50));
  const double frozen = stamp();
  // A beat revives it.
  ASSERT_TRUE(WaitFor([&] {
    h.Beat();
    return stamp() > frozen;
  }));
}

TEST_F(HealthFileTest, EmptyPathIsDisabled) {
  HealthFile h("", "worker", "w");
  EXPECT_FALSE(h.enabled());
  h.Set("idle", true);
  h.Stop();
  EXPECT_EQ(h.last_error(), "");
}

TEST_F(HealthFileTest, UnwritablePathIsAnErrorNamingTheOption) {
  fs::create_directories(dir_);
  std::ofstream(dir_ / "file") << "x";
  const std::string p = (dir_ / "file" / "h.json").string();  // parent is a regular file
  try {
    HealthFile h(p, "worker", "w");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--health-file"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(p.substr(0, p.size() - 7)), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace powerflex::runtime
