#pragma once
// The forward pass and the Jacobian of an Mlp as the Levenberg-Marquardt trainer needs them
// (lm_trainer.h): the fit's own evaluation of the network, built for speed.
//
// - The inputs are normalised once per fit (they do not change while it runs).
// - Samples are processed 8 at a time, one per lane: one 8-double vector with AVX-512F, two
//   4-double vectors with AVX2 (chosen at run time), otherwise the same operations on SSE2
//   pairs. No operation mixes lanes, so a sample's values do not depend on its chunk, its
//   lane, the padding or the vector width.
// - tanh is FastTanh in double (mlp_float.h: within 1e-15 of std::tanh, tested), vectorised.
// - Forward keeps each chunk's activations, so the Jacobian at the same parameters is only
//   the backward pass: after an accepted LM step the trial's forward pass is not repeated.
// - Fixed rounding order: z_i = b_i + W_i0 a_0 + W_i1 a_1 + ... in order; the backward sums
//   W^T delta over the next layer's units in order; no fused multiply-add (this file is
//   built with -ffp-contract=off and the vector paths without the "fma" target). The SSE2,
//   AVX2 and AVX-512 paths therefore give the same bits (tested), and so do any chunking and
//   any thread count: models do not depend on the machine's vector unit, the workers or the
//   threads.
//
// The network the fit shapes is the Mlp itself: its evaluation (std::tanh) differs from this
// one by rounding only (~1e-15 relative per activation).

#include <Eigen/Core>
#include <vector>

#include "powerflex/core/mlp.h"
#include "powerflex/core/vector_isa.h"

namespace powerflex {
namespace internal {

class FitKernel {
 public:
  /// X: inputs x n samples in physical units, normalised here with net's input map. The
  /// samples are split into chunks of `chunk` samples (a multiple of 8; the last may be
  /// shorter), the unit of work of a thread. max_isa caps the vector path (tests).
  FitKernel(const Mlp& net, const Eigen::Ref<const Eigen::MatrixXd>& X, Eigen::Index chunk,
            VectorIsa max_isa = VectorIsa::kAvx512);

  Eigen::Index samples() const { return n_; }
  Eigen::Index chunks() const { return chunks_; }
  /// First sample and length of chunk c.
  Eigen::Index ChunkBegin(Eigen::Index c) const { return c * chunk_; }
  Eigen::Index ChunkLength(Eigen::Index c) const;

  /// Normalised outputs of chunk c's samples at `params` (the Mlp's layout), written to
  /// y_norm[0 .. ChunkLength(c)); keeps the chunk's activations for Jacobian. Chunks are
  /// independent: different chunks may run on different threads at once.
  void Forward(const double* params, Eigen::Index c, double* y_norm);

  /// Rows ChunkBegin(c) .. of J = d y_norm / d params (column-major, leading dimension ld,
  /// column p = parameter p of the Mlp's layout) at the parameters of chunk c's last Forward.
  void Jacobian(const double* params, Eigen::Index c, double* J, Eigen::Index ld);

  /// "avx512", "avx2" or "sse2": the path this kernel takes.
  const char* Isa() const;

 private:
  std::vector<int> sizes_;         // {inputs, hidden..., 1}
  std::vector<Eigen::Index> off_;  // parameter offset of each layer's W
  std::vector<int> act_off_;       // offset (in units) of each hidden layer's activations
  int hidden_units_ = 0;           // sum of the hidden widths
  Eigen::Index n_ = 0;
  Eigen::Index chunk_ = 0;
  Eigen::Index chunks_ = 0;
  VectorIsa isa_ = VectorIsa::kBaseline;
  std::vector<double> x_;  // normalised inputs, per block of 8 samples: input j at [j * 8 + lane]
  std::vector<std::vector<double>> act_;    // per chunk: per block, hidden unit u at [u * 8 + lane]
  std::vector<std::vector<double>> delta_;  // per chunk: one block's sensitivities (scratch)
};

/// tr(H^-1) from the lower Cholesky factor L of H (H = L L^T; only L's lower triangle is
/// read): ||L^-1||_F^2, with L^-1 by forward substitution column by column, skipping the
/// zeros above the diagonal (P^3 / 6 multiply-adds, against P^3 / 2 for a triangular solve of
/// the identity). Element-wise loops in a fixed order, no fused multiply-add: the same bits on
/// every vector path (max_isa caps it; tested). The columns are shared out over `threads`
/// (1: serial; <= 0: OpenMP's default) and their norms summed in column order, so the result
/// does not depend on the threads. Not finite if L has a zero or non-finite diagonal entry.
/// Eight columns are substituted side by side (one load of L per row serves all eight), each
/// with exactly the operations of its own substitution.
double TraceOfInverseFromCholesky(const Eigen::MatrixXd& L, int threads = 1,
                                  VectorIsa max_isa = VectorIsa::kAvx512);

/// The same trace one column at a time, plainly (the definition; the tests' reference).
double TraceOfInverseColumnByColumn(const Eigen::MatrixXd& L);

}  // namespace internal
}  // namespace powerflex
