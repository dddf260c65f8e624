#include "powerflex/core/vector_isa.h"

#include "cpu_features.h"

namespace powerflex {
namespace internal {

VectorIsa BestVectorIsa(VectorIsa max_isa) {
  if (max_isa >= VectorIsa::kAvx512 && CpuHasAvx512f()) return VectorIsa::kAvx512;
  if (max_isa >= VectorIsa::kAvx2 && CpuHasAvx2()) return VectorIsa::kAvx2;
  return VectorIsa::kBaseline;
}

const char* ToString(VectorIsa isa) {
  switch (isa) {
    case VectorIsa::kAvx512:
      return "avx512";
    case VectorIsa::kAvx2:
      return "avx2";
    case VectorIsa::kBaseline:
      break;
  }
  return "sse2";
}

}  // namespace internal
}  // namespace powerflex
