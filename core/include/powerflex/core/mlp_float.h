#pragma once
// Single- and double-precision SIMD copies of an Mlp for the Bellman-target kernel and the
// screens of Decide (bellman_kernel.h, phi_screen.h).
//
// Layout: candidates are processed a vector at a time (16 floats or 8 doubles per 64-byte
// AVX-512 vector, 8 or 4 per 32-byte vector on the other paths; batches are padded to
// kLanes, the larger), one candidate per SIMD lane; the activations of a block are kept as
// one vector per unit, so a layer is out * in multiply-adds of a broadcast weight with a
// vector of activations. No operation mixes lanes, so a candidate's value does not depend on
// its block, its lane or the batch.
//
// tanh is FastTanh: tanh(x) = (e - 1) / (e + 1), e = exp(2x) by a Cody-Waite reduction
// 2x = n ln2 + r, |r| <= ln2 / 2, and a Taylor polynomial of exp(r):
//   float:  degree 6 (truncation < (ln2/2)^7 / 7! = 1.2e-7 relative), x clamped to [-9, 9]
//           (tanh(9) = 1 - 3e-8); max abs error against std::tanh below 5e-7 (tested);
//   double: degree 13 (truncation < 4e-18 relative), x clamped to [-19, 19]; max abs error
//           against std::tanh below 1e-15 (tested).
//
// Instruction set: the kernel is compiled three times, for the x86-64 baseline (SSE2) and,
// unless the CMake option POWERFLEX_KERNEL_AVX2 is OFF, for AVX2+FMA and AVX-512F+FMA, chosen
// at run time by CPUID. The AVX2 and AVX-512 paths give the same bits (the same lane-wise
// source; tested); the baseline differs from them in rounding (FMA rounds once), so results
// are bit-identical for any number of threads and workers on machines that take an FMA path
// or none (Isa() says which);
// build with -DPOWERFLEX_KERNEL_AVX2=OFF for the same bits on every x86-64 machine. (The
// default kernel and Decide use these networks only to screen: their results are those of the
// double Mlp, bit for bit, on either path.)

#include <vector>

#include "powerflex/core/mlp.h"
#include "powerflex/core/vector_isa.h"

namespace powerflex {

/// The tested bounds on |FastTanh(x) - std::tanh(x)| that OutputErrorBound uses.
constexpr double kFastTanhErrorFloat = 5e-7;
constexpr double kFastTanhErrorDouble = 1e-15;

template <typename T>
class SimdMlp {
 public:
  /// The padding unit of a batch: the lanes of the widest vector (64 bytes).
  static constexpr int kLanes = static_cast<int>(64 / sizeof(T));

  SimdMlp() = default;
  /// Copies the parameters (rounded to T) and the normalisation (kept in double). With
  /// skip_zero_columns (the default), each row's sum skips the exactly-zero weights before
  /// its first and after its last non-zero one (the same bits; false: every column, kept for
  /// the tests that show it). max_isa caps the vector path (tests and benchmarks).
  explicit SimdMlp(const Mlp& net, bool skip_zero_columns = true,
                   internal::VectorIsa max_isa = internal::VectorIsa::kAvx512);

  int inputs() const { return sizes_.empty() ? 0 : sizes_.front(); }
  const std::vector<int>& layer_sizes() const { return sizes_; }
  const MlpNormalization& normalization() const { return norm_; }

  /// Normalised outputs y_norm of n candidates (n a multiple of kLanes). `in` holds the
  /// normalised inputs, input i of candidate c at in[i * stride + c]. `out` has n values.
  void EvaluateNormalized(const T* in, long stride, long n, T* out) const;

  /// Flops of one candidate's layer products (2 * the multiply-adds the rows' sums do: out *
  /// in for a dense layer, less the skipped zero columns): the "matrix-multiply part" the
  /// benchmarks compare with the machine's GEMM rate.
  double MatmulFlopsPerCandidate() const;

  /// As EvaluateNormalized but with tanh replaced by the identity: the layer products alone
  /// (benchmarks only).
  void MatmulOnly(const T* in, long stride, long n, T* out) const;

  /// A bound on |EvaluateNormalized - the double Mlp's normalised output| for inputs with
  /// |normalised input| <= max_abs_input, from a forward error analysis (u = 2^-24 or 2^-53):
  /// a layer whose inputs are known to D and bounded by A gives
  ///   |z_f - z| <= sum_j |W_ij| D + r (in + 3) u (|b_i| + sum_j |W_ij| (A + D))
  /// (weight rounding, products and the sequential sums, with or without FMA; r = 1 for
  /// float, r = 2 for double, where the double Mlp's own rounding is of the same size);
  /// FastTanh adds its tested error (kFastTanhError*) and is 1-Lipschitz; hidden activations
  /// are bounded by 1.
  double OutputErrorBound(double max_abs_input) const;

  /// "avx512+fma", "avx2+fma" or "sse2": the code path this network takes.
  const char* Isa() const;

 private:
  std::vector<int> sizes_;
  std::vector<T> W_;  // per layer, row-major out x in
  std::vector<T> b_;
  std::vector<long> w_off_, b_off_;
  // Per output row of each layer (indexed as b_): the columns [j_lo, j_hi) outside which the
  // row's weights are exactly zero, so the sums skip them (an ensemble's block-diagonal
  // layers: EnsembleHiddenLayers). Adding a zero product never changes a sum that starts at
  // +0 + b_i (it is never -0), so the bits are those of the full sum.
  std::vector<int> j_lo_, j_hi_;
  std::vector<double> row_abs_w_, abs_b_;  // per output row of each layer: sum |W_ij|, |b_i|
  MlpNormalization norm_;
  internal::VectorIsa isa_ = internal::VectorIsa::kBaseline;
  // K > 1: the network is the mean of K (inputs, 8, 8, 1) networks stored block-diagonally
  // (adp.h), evaluated member by member in registers with the generic path's bits; else 0.
  int ensemble_ = 0;
};

extern template class SimdMlp<float>;
extern template class SimdMlp<double>;

using FloatMlp = SimdMlp<float>;
using DoubleSimdMlp = SimdMlp<double>;

/// The tanh of SimdMlp, one value (same arithmetic as one SIMD lane on the baseline path).
float FastTanh(float x);
double FastTanh(double x);

}  // namespace powerflex
