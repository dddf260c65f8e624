#pragma once
// The bodies of the file-loader fuzz targets, shared by the libFuzzer executables
// (fuzz/libfuzzer_main.cc, built with POWERFLEX_FUZZ) and the corpus replay test of the
// default suite (tests/fuzz/replay_test.cc).
//
// Each body feeds the bytes of one input to an io entry point and returns what happened:
// kLoaded after the invariants of a successful load were checked, or kRejected with the
// io::LoadError message. The documented error is io::LoadError only; any other exception
// propagates (libFuzzer reports it as a crash, the replay test as a failure), and a violated
// invariant throws InvariantViolation.
//
// Input layouts (the corpus files in tests/fuzz/corpus/<target>/ follow them):
//   config_toml      the TOML text
//   drive_cycle_csv  byte 0 selects CycleLoadOptions::vehicle, byte 1 resample_dt_s (see
//                    CycleOptionsFromBytes), the rest is the CSV text
//   engine_data_csv  the fuel-map CSV, a NUL byte, the full-load CSV
//   model_set_json   the model_set.json text (expected digests: kConfigDigest, kCycleDigest)
//   model_step_json  the steps/phi_k.json text (same digests)

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "powerflex/io/cycle_loader.h"

namespace powerflex::fuzz {

/// What one input did.
enum class Outcome { kLoaded, kRejected };

struct Result {
  Outcome outcome = Outcome::kRejected;
  std::string message;  ///< the LoadError message when rejected (never empty), else ""
};

/// A successful load broke an invariant of its documented result, or a rejection came with an
/// empty message: a bug in the loader.
class InvariantViolation : public std::logic_error {
 public:
  explicit InvariantViolation(const std::string& what) : std::logic_error(what) {}
};

/// The digests the model-file targets expect (the corpus seeds carry them).
extern const char* const kConfigDigest;
extern const char* const kCycleDigest;

/// The source names the targets pass to the parsers (they start every message).
extern const char* const kConfigSource;     ///< "fuzz/config.toml"
extern const char* const kCycleSource;      ///< "fuzz/cycle.csv" (cycle name "cycle")
extern const char* const kFuelMapSource;    ///< "fuzz/fuel_map.csv"
extern const char* const kMaxTorqueSource;  ///< "fuzz/max_torque.csv"
extern const char* const kModelSetSource;   ///< "fuzz/model_set.json"
extern const char* const kModelStepSource;  ///< "fuzz/phi_k.json"

/// Byte 0 modulo 10: 0 no vehicle, 1..7 vehicle 0..6, 8 vehicle -1, 9 vehicle 1000000.
/// Byte 1 modulo 12 indexes {unset, 1, 0.1, 0.5, 0.3, 2.5, 1e-3, 0, -1, NaN, +inf, 1e-300}.
io::CycleLoadOptions CycleOptionsFromBytes(unsigned char vehicle_byte, unsigned char resample_byte);

Result FuzzConfigToml(std::string_view data);
Result FuzzDriveCycleCsv(std::string_view data);
Result FuzzEngineDataCsv(std::string_view data);
Result FuzzModelSetJson(std::string_view data);
Result FuzzModelStepJson(std::string_view data);

/// One fuzz target: its name (the corpus directory and the executable fuzz_<name>) and body.
struct Target {
  const char* name;
  Result (*run)(std::string_view data);
  std::size_t max_len;  ///< -max_len of the libFuzzer runs (bytes); seeds are cut to it
};

/// Every target, in a fixed order.
const std::vector<Target>& Targets();

/// The target called `name`, or nullptr.
const Target* FindTarget(std::string_view name);

}  // namespace powerflex::fuzz
