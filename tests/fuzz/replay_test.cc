// Replays every file of tests/fuzz/corpus/<target>/ and tests/fuzz/regressions/<target>/
// through the same target bodies the libFuzzer executables run (fuzz/.../targets.h), with the
// normal compiler: no input may crash or throw anything but io::LoadError, a rejection must
// carry a message naming the source, and a load must pass the target's invariants. Files
// named "ok-*" must load and "bad-*" must be rejected (the hand-made seeds and reproducers say
// which they are); fuzzer-found files (hash names) may do either. With the service built, the
// message targets (message_targets.h: captured CDR payloads, "ok-*" as real processes sent
// them) are replayed the same way.

#include <gtest/gtest.h>

#include <algorithm>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "powerflex/fuzz/targets.h"
#ifdef POWERFLEX_FUZZ_MESSAGES
#include "powerflex/fuzz/message_targets.h"
#endif

namespace powerflex::fuzz {
namespace {

namespace fs = std::filesystem;

const fs::path kFuzzDir = fs::path(POWERFLEX_SOURCE_DIR) / "tests" / "fuzz";

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The input files of one target under `kind` (corpus or regressions), sorted; notes (*.md)
// are not inputs.
std::vector<fs::path> Inputs(const std::string& kind, const std::string& target) {
  std::vector<fs::path> files;
  const fs::path dir = kFuzzDir / kind / target;
  if (!fs::is_directory(dir)) return files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.is_regular_file() && entry.path().extension() != ".md") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

struct Counts {
  int loaded = 0;
  int rejected = 0;
};

Counts Replay(const Target& target, const std::vector<fs::path>& files) {
  Counts counts;
  for (const fs::path& file : files) {
    const std::string name = file.filename().string();
    SCOPED_TRACE(file.string());
    Result result;
    try {
      result = target.run(ReadBytes(file));
    } catch (const std::exception& e) {
      ADD_FAILURE() << file << ": threw something other than io::LoadError: " << e.what();
      continue;
    }
    if (result.outcome == Outcome::kLoaded) {
      ++counts.loaded;
      EXPECT_EQ(name.rfind("bad-", 0), std::string::npos)
          << file << " loaded, expected a LoadError";
    } else {
      ++counts.rejected;
      EXPECT_FALSE(result.message.empty()) << file;
      EXPECT_EQ(name.rfind("ok-", 0), std::string::npos)
          << file << " was rejected, expected to load: " << result.message;
    }
  }
  return counts;
}

class ReplayTest : public ::testing::TestWithParam<const char*> {};

const Target* FindAnyTarget(const char* name) {
  if (const Target* t = FindTarget(name)) return t;
#ifdef POWERFLEX_FUZZ_MESSAGES
  if (const Target* t = FindMessageTarget(name)) return t;
#endif
  return nullptr;
}

TEST_P(ReplayTest, CorpusAndRegressions) {
  const Target* target = FindAnyTarget(GetParam());
  ASSERT_NE(target, nullptr);
  const std::vector<fs::path> corpus = Inputs("corpus", target->name);
  // The seeds (from data/ and configs/, or captured) must be there, some loading and some
  // rejected.
  ASSERT_FALSE(corpus.empty()) << "no corpus for " << target->name << " under " << kFuzzDir;
  const Counts c = Replay(*target, corpus);
  EXPECT_GT(c.loaded, 0);
  EXPECT_GT(c.rejected, 0);
  Replay(*target, Inputs("regressions", target->name));
}

INSTANTIATE_TEST_SUITE_P(AllTargets, ReplayTest,
                         ::testing::Values("config_toml", "drive_cycle_csv", "engine_data_csv",
                                           "model_set_json", "model_step_json"),
                         [](const ::testing::TestParamInfo<const char*>& param) {
                           return std::string(param.param);
                         });

TEST(ReplayTest, EveryTargetIsReplayed) {
  // A new target must be added to the list above.
  EXPECT_EQ(Targets().size(), 5u);
}

#ifdef POWERFLEX_FUZZ_MESSAGES
INSTANTIATE_TEST_SUITE_P(MessageTargets, ReplayTest,
                         ::testing::Values("job_spec_cdr", "reach_layer_cdr", "task_cdr",
                                           "result_cdr", "model_cdr", "worker_status_cdr",
                                           "job_progress_cdr", "job_request_cdr"),
                         [](const ::testing::TestParamInfo<const char*>& param) {
                           return std::string(param.param);
                         });

TEST(ReplayTest, EveryMessageTargetIsReplayed) {
  // One per message type of idl/powerflex.idl; a new one must be added to the list above.
  EXPECT_EQ(MessageTargets().size(), 8u);
}
#endif

}  // namespace
}  // namespace powerflex::fuzz
