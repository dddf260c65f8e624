#pragma once
// A single-precision, SIMD copy of an Mlp for the Bellman-target kernel (bellman_kernel.h).
//
// Layout: candidates are processed kLanes at a time, one candidate per SIMD lane; the
// activations of a block are kept as one vector per unit, so a layer is out * in
// multiply-adds of a broadcast weight with a vector of kLanes activations. No operation
// mixes lanes, so a candidate's value does not depend on its block, its lane or the batch.
//
// tanh is FastTanh: tanh(x) = (e - 1) / (e + 1), e = exp(2x) by a Cody-Waite reduction
// 2x = n ln2 + r, |r| <= ln2 / 2, and a degree-6 Taylor polynomial of exp(r) (truncation
// < (ln2/2)^7 / 5040 = 1.2e-7 relative), x clamped to [-9, 9] (tanh(9) = 1 - 3e-8). Max abs
// error against std::tanh is below 5e-7 on the whole line (tested).
//
// Instruction set: the kernel is compiled twice, for the x86-64 baseline (SSE2) and, unless
// the CMake option POWERFLEX_KERNEL_AVX2 is OFF, for AVX2+FMA, chosen once at run time by
// CPUID. The two differ in rounding (FMA rounds once), so results are bit-identical for any
// number of threads and workers on machines that take the same path (Isa() says which);
// build with -DPOWERFLEX_KERNEL_AVX2=OFF for the same bits on every x86-64 machine.

#include <vector>

#include "powerflex/core/mlp.h"

namespace powerflex {

class FloatMlp {
 public:
  static constexpr int kLanes = 8;

  FloatMlp() = default;
  /// Copies the parameters (rounded to float) and the normalisation (kept in double).
  explicit FloatMlp(const Mlp& net);

  int inputs() const { return sizes_.empty() ? 0 : sizes_.front(); }
  const std::vector<int>& layer_sizes() const { return sizes_; }
  const MlpNormalization& normalization() const { return norm_; }

  /// Normalised outputs y_norm of n candidates (n a multiple of kLanes). `in` holds the
  /// normalised inputs, input i of candidate c at in[i * stride + c]. `out` has n floats.
  void EvaluateNormalized(const float* in, long stride, long n, float* out) const;

  /// Flops of one candidate's layer products (2 * sum of out * in): the "matrix-multiply
  /// part" the benchmarks compare with the machine's GEMM rate.
  double MatmulFlopsPerCandidate() const;

  /// As EvaluateNormalized but with tanh replaced by the identity: the layer products alone
  /// (benchmarks only).
  void MatmulOnly(const float* in, long stride, long n, float* out) const;

  /// A bound on |EvaluateNormalized - the double network's normalised output| for inputs
  /// with |normalised input| <= max_abs_input, from a forward error analysis (u = 2^-24):
  /// a layer whose inputs are known to D and bounded by A gives
  ///   |z_f - z| <= sum_j |W_ij| D + (in + 3) u (|b_i| + sum_j |W_ij| (A + D))
  /// (weight rounding, products and the sequential sums, with or without FMA); FastTanh adds
  /// 5e-7 (tested) and is 1-Lipschitz; hidden activations are bounded by 1.
  double OutputErrorBound(double max_abs_input) const;

  /// "avx2+fma" or "sse2": the code path this process uses.
  static const char* Isa();

 private:
  std::vector<int> sizes_;
  std::vector<float> W_;  // per layer, row-major out x in
  std::vector<float> b_;
  std::vector<long> w_off_, b_off_;
  std::vector<double> row_abs_w_, abs_b_;  // per output row of each layer: sum |W_ij|, |b_i|
  MlpNormalization norm_;
};

/// The tanh of FloatMlp, one value (same arithmetic as one SIMD lane on the baseline path).
float FastTanh(float x);

}  // namespace powerflex
