// ParseConfigToml and non-ASCII text: allowed in comments only (toml++ 3.3.0 has undefined
// behaviour on some non-ASCII code points elsewhere; see RejectNonAsciiOutsideComments).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "io_test_helpers.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/errors.h"

namespace powerflex::io {
namespace {

using ::powerflex::test::LoadErrorMessage;

std::string ErrorFor(const std::string& text) {
  return LoadErrorMessage([&] { ParseConfigToml(text, "cfg.toml"); });
}

TEST(ConfigNonAsciiTest, AllowedInComments) {
  const ProblemConfig c = ParseConfigToml(
      "# Gr\xC3\xB6\xC3\x9F" "e in N\xC2\xB7m\n"
      "time_step_s = 0.5 # \xC3\xA9 \"# not a string \xC3\xA9\n"
      "[adp] # \xE2\x80\x80\n"
      "seed = \"12\" # '\xC2\xA7\n",
      "cfg.toml");
  EXPECT_EQ(c.time_step_s, 0.5);
  EXPECT_EQ(c.adp.seed, 12u);
}

TEST(ConfigNonAsciiTest, ByteOrderMarkIsAccepted) {
  EXPECT_EQ(ParseConfigToml("\xEF\xBB\xBFtime_step_s = 0.5\n", "cfg.toml").time_step_s, 0.5);
}

TEST(ConfigNonAsciiTest, RefusedOutsideCommentsWithPosition) {
  // After a value (the input the fuzzer found: U+0268).
  EXPECT_EQ(ErrorFor("time_step_s = 10\xC9\xA8\n"),
            "cfg.toml:1:17: non-ASCII character outside a comment (byte 0xC9); keys and values "
            "of a powerflex config are ASCII");
  // In a key, on line 2.
  EXPECT_THAT(ErrorFor("[adp]\nse\xC3\xA9" "d = 1\n"), ::testing::StartsWith("cfg.toml:2:3: non-ASCII"));
  // In strings of all four kinds, also after an escape and a line-ending backslash
  // (marzer/tomlplusplus#190: valid TOML that reached the undefined behaviour).
  EXPECT_THAT(ErrorFor("[adp]\nseed = \"1\xC2\xA7\"\n"), ::testing::StartsWith("cfg.toml:2:10:"));
  EXPECT_THAT(ErrorFor("[adp]\nseed = \"\\\xC2\xA7\"\n"), ::testing::StartsWith("cfg.toml:2:10:"));
  EXPECT_THAT(ErrorFor("[adp]\nseed = '1\xC2\xA7'\n"), ::testing::StartsWith("cfg.toml:2:10:"));
  EXPECT_THAT(ErrorFor("s = \"\"\"\\\n\xC2\xA7\"\"\"\n"), ::testing::StartsWith("cfg.toml:2:1:"));
  EXPECT_THAT(ErrorFor("s = '''\n# \xC2\xA7'''\n"), ::testing::StartsWith("cfg.toml:2:3:"));
  // A '#' inside a string is not a comment; closing runs of 4 and 5 quotes end the string.
  EXPECT_THAT(ErrorFor("s = \"#\" \xC2\xA7\n"), ::testing::StartsWith("cfg.toml:1:9:"));
  EXPECT_THAT(ErrorFor("s = \"\"\"a\"\"\"\" \xC2\xA7\n"), ::testing::StartsWith("cfg.toml:1:14:"));
  EXPECT_THAT(ErrorFor("s = '''a''''' \xC2\xA7\n"), ::testing::StartsWith("cfg.toml:1:15:"));
  // An empty string does not open one.
  EXPECT_THAT(ErrorFor("s = \"\" \xC2\xA7\n"), ::testing::StartsWith("cfg.toml:1:8:"));
}

TEST(ConfigNonAsciiTest, CommentsAfterStringsStillAllowNonAscii) {
  // A multi-line string closed by four quotes (one of content): what follows is a comment.
  EXPECT_EQ(ErrorFor("s = \"\"\"a\"\"\"\"  # \xC2\xA7\n"),
            ErrorFor("s = \"\"\"a\"\"\"\"\n"));  // both: the unknown key 's', no non-ASCII error
  EXPECT_THAT(ErrorFor("s = \"\"\"a\"\"\"\"\n"), ::testing::HasSubstr("unknown key 's'"));
}

}  // namespace
}  // namespace powerflex::io
