#pragma once
// The trained model set on disk, and its digest.
//
// File format (JSON, UTF-8), "model_set.json":
//   {
//     "format": "powerflex-model-set", "version": 1,
//     "mode": "fixed" | "flexible", "steps": N, "clamp_nonnegative": true | false,
//     "exact_tail_steps": M,        // only when M > 0 (AdpOptions::exact_tail_steps)
//     "config_digest": "<sha256 hex of the config>", "cycle_digest": "<sha256 hex>",
//     "model_digest": "<ModelSetDigest>",
//     "models": [ { "step": k, "layer_sizes": [in, h1, ..., 1],
//                   "params": [p_0, ...],            // Mlp flat layout, doubles, round-trip exact
//                   "input_offset": [...], "input_scale": [...],
//                   "output_offset": o, "output_scale": s,
//                   "fit": { "iterations": i, "termination": "...", "train_rmse": r,
//                            "holdout_rmse": r | null, "effective_params": g } },
//                 ... ]                                           // k = 0 .. N-M-1
//   }
// phi_N is the terminal penalty psi and is not stored, nor is an exact tail (phi_k = V_k for
// k >= N - M): it is a function of the config and cycle (SolveExactTail), attached by the
// reader. A step file, "steps/phi_<k>.json", has
// the same header fields with "format": "powerflex-model-step", no "model_digest", and one
// entry of "models" under "model".

#include <string>
#include <string_view>

#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"

namespace powerflex::io {

/// SHA-256 over, for k = 0 .. N-1 in order: k, the layer sizes, the parameters, the input
/// offsets and scales, the output offset and scale (int64 little-endian and IEEE-754 double
/// bytes), preceded by the mode and N; a step of the exact tail as k and -1, then the tail's
/// first step. Two runs that trained the same models give the same string.
std::string ModelSetDigest(const AdpModelSet& set);

/// Writes the model set (AdpModelSet::Complete). Throws std::runtime_error naming the path.
void SaveModelSetJson(const std::string& path, const AdpModelSet& set,
                      const std::string& config_digest, const std::string& cycle_digest);

/// Writes one trained step as "powerflex-model-step" JSON (the set's header fields, one entry
/// of "models" under "model" and "checksum": StepChecksum), atomically: temp file, fsync,
/// rename, fsync of the directory. The coordinator writes one per finished step into its job
/// directory (its checkpoints).
void SaveModelStepJson(const std::string& path, const AdpModelSet& set, int k,
                       const std::string& config_digest, const std::string& cycle_digest);

/// SHA-256 over one trained step: the header fields, k, the network (sizes, parameters,
/// normalisation) and its fit summary. Throws std::invalid_argument if step k is not trained.
std::string StepChecksum(const AdpModelSet& set, int k);

/// Loads a checkpoint written by SaveModelStepJson into step k of *set, after checking the
/// format, the config and cycle digests, that it belongs to a set of *set's shape, and its
/// checksum. A torn, corrupted or foreign file is a LoadError naming the path and what is
/// wrong; *set is then unchanged.
void LoadModelStepJson(const std::string& path, const std::string& expected_config_digest,
                       const std::string& expected_cycle_digest, int k, AdpModelSet* set);

/// Loads a model set and checks it was trained for this config and cycle: a mismatch is a
/// LoadError that says which digest differs and both values. Malformed files are LoadErrors
/// naming the path and the field. A set with an exact tail comes back with the tail declared
/// (AdpModelSet::tail_start) but not attached: attach SolveExactTail's (core/adp.h).
/// Throws only LoadError.
AdpModelSet LoadModelSetJson(const std::string& path, const std::string& expected_config_digest,
                             const std::string& expected_cycle_digest);

/// LoadModelSetJson on JSON text already in memory; `source_name` takes the place of the path
/// in every message.
AdpModelSet ParseModelSetJson(std::string_view text, const std::string& source_name,
                              const std::string& expected_config_digest,
                              const std::string& expected_cycle_digest);

/// One step file read back: the header of the set it belongs to and its one model.
struct ModelStepFile {
  Mode mode = Mode::kFlexible;
  int steps = 0;  ///< N of the set, >= 1
  bool clamp_nonnegative = true;
  double log_scale_g = 0.0;
  int step = 0;    ///< k, in [0, steps)
  Mlp net{1, {}};  ///< phi_k, inputs AdpModelSet::Inputs(mode)
  FitSummary fit;
};

/// Loads a step file written by SaveModelStepJson, with the same checks as LoadModelSetJson
/// (digests, header, the model). Throws only LoadError, naming the path and the field.
ModelStepFile LoadModelStepJson(const std::string& path, const std::string& expected_config_digest,
                                const std::string& expected_cycle_digest);

/// LoadModelStepJson on JSON text already in memory.
ModelStepFile ParseModelStepJson(std::string_view text, const std::string& source_name,
                                 const std::string& expected_config_digest,
                                 const std::string& expected_cycle_digest);

}  // namespace powerflex::io
