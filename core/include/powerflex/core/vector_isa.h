#pragma once
// The vector instruction sets the kernels with run-time dispatch can use (gram.cc,
// fit_kernel.cc). Each path performs the same rounded operations in the same order, so the
// choice changes the speed, never the bits (tested per kernel). A kernel takes the best the
// CPU has up to a given level; tests pass a lower level to compare the paths.

namespace powerflex {
namespace internal {

enum class VectorIsa {
  kBaseline = 0,  // x86-64 baseline (SSE2) or the compiler's generic vectors
  kAvx2 = 1,      // 256-bit AVX2 (no FMA: the rounding stays that of the baseline)
  kAvx512 = 2,    // 512-bit AVX-512F (no FMA)
};

/// The best level this CPU has, capped at `max_isa`.
VectorIsa BestVectorIsa(VectorIsa max_isa = VectorIsa::kAvx512);

/// "avx512", "avx2" or "sse2".
const char* ToString(VectorIsa isa);

}  // namespace internal
}  // namespace powerflex
