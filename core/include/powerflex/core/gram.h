#pragma once
// J^T J for the Levenberg-Marquardt trainer (lm_trainer.h): the lower triangle of the Gram
// matrix of J's columns, each entry with one fixed summation order, whatever the machine,
// the vector unit used or the number of threads.
//
// The order (for columns a, b of length n >= 4, products p_s = a_s * b_s, each rounded):
//   four lane sums L_r = p_r + p_{r+4} + p_{r+8} + ...  over s < 4 floor(n / 4), r = 0..3,
//   c0 = L_0 + L_2,  c1 = L_1 + L_3,
//   if n mod 4 >= 2:  c0 += p_{4m},  c1 += p_{4m+1}   (4m = 4 floor(n / 4)),
//   result = c0 + c1,  then + p_{n-1} if n is odd;
// n = 2, 3: (p_0 + p_1) [+ p_2]; n = 1: p_0. No fused multiply-add anywhere (this file is
// built with -ffp-contract=off). This is exactly the order of Eigen 3.4's a.dot(b) with SSE2
// packets (two lane pairs, Redux.h), which is what the trainer used before: the models and
// results stay the same bits (test GramTest.SameBitsAsEigenSse2Dot).
//
// Computed 3 x 4 entries at a time with 4-double vector lanes: AVX2 when the CPU has it
// (chosen at run time), otherwise the same operations on SSE2 pairs; with AVX-512F, 6 x 4
// entries at a time with two entries' four lanes in each 8-double vector. Every path gives
// the same bits (tested).

#include <Eigen/Core>

#include "powerflex/core/vector_isa.h"

namespace powerflex {
namespace internal {

/// gram(i, j) = column i . column j of J for i >= j, in the order above; the strict upper
/// triangle is set to zero. gram is resized to P x P. Work is split over `threads` by
/// column blocks (1: serial; <= 0: OpenMP's default); every entry is computed by one thread
/// in the same order, so the result does not depend on `threads`. max_isa caps the vector
/// path (for the tests: every path gives the same bits).
void LowerGram(const Eigen::MatrixXd& J, Eigen::MatrixXd* gram, int threads = 1,
               VectorIsa max_isa = VectorIsa::kAvx512);

/// One entry in the order above, plainly (the reference of the tests).
double GramEntryReference(const double* a, const double* b, Eigen::Index n);

}  // namespace internal
}  // namespace powerflex
