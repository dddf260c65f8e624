// io::WriteFileAtomically: replaces whole, leaves no temporary, names the path on failure,
// the same bytes with either durability.
#include "powerflex/io/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>

#include "test_util.h"

namespace powerflex::io {
namespace {

namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void TearDown() override { fs::remove_all(dir_); }
  const fs::path dir_ = test::MakeTempDir("pf-atomic");
};

TEST_F(AtomicFileTest, ReplacesTheWholeFileAndLeavesNoTemporary) {
  for (const Durability d : {Durability::kAtomic, Durability::kDurable}) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);  // empty for each durability
    const fs::path p = dir_ / "h.json";
    WriteFileAtomically(p.string(), "a longer first text\n", d);
    EXPECT_EQ(test::ReadFile(p.string()), "a longer first text\n");
    WriteFileAtomically(p.string(), "second\n", d);
    EXPECT_EQ(test::ReadFile(p.string()), "second\n");  // not the tail of the longer first text
    const std::string binary("\0\x01\xff", 3);
    WriteFileAtomically(p.string(), binary, d);
    EXPECT_EQ(test::ReadFile(p.string()), binary);
    int entries = 0;
    for (const auto& e : fs::directory_iterator(dir_)) {
      ++entries;
      EXPECT_EQ(e.path().filename(), "h.json");
    }
    EXPECT_EQ(entries, 1);
  }
}

TEST_F(AtomicFileTest, TheTemporaryIsThePathWithTmp) {
  EXPECT_EQ(TemporaryPathOf("/a/b/phi_3.json"), "/a/b/phi_3.json.tmp");
}

TEST_F(AtomicFileTest, NamesThePathOnFailureAndKeepsTheOldFile) {
  const fs::path p = dir_ / "missing" / "h.json";
  try {
    WriteFileAtomically(p.string(), "x");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find((dir_ / "missing").string()), std::string::npos)
        << e.what();
  }
  // The target is a directory: the rename fails, the temporary is removed, the name is in
  // the message.
  fs::create_directories(dir_ / "target");
  const fs::path t = dir_ / "target";
  try {
    WriteFileAtomically(t.string(), "x");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(t.string()), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(TemporaryPathOf(t.string())));
  EXPECT_TRUE(fs::is_directory(t));
}

}  // namespace
}  // namespace powerflex::io
