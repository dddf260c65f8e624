#include "powerflex/core/gram.h"

#include <algorithm>
#include <cstdint>

#include "powerflex/core/check.h"
#include "cpu_features.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/vector_isa.h"

// The summation order of gram.h needs every product and sum rounded on its own.
#ifdef __FAST_MATH__
#error "gram.cc must not be built with -ffast-math (the Gram matrix has a fixed rounding order)"
#endif

namespace powerflex {
namespace internal {
namespace {

// GCC/Clang vector extension: 4 doubles, lane r = samples s with s mod 4 = r. On the baseline
// target one vector op is two SSE2 ops; under target("avx2") one AVX op. No "fma" target and
// -ffp-contract=off (core/CMakeLists.txt): a * b + c stays a rounded product, then a sum.
typedef double V4 __attribute__((vector_size(32)));
typedef double V4u __attribute__((vector_size(32), aligned(8)));  // for unaligned loads

#define PF_AI inline __attribute__((always_inline))

// Unaligned load (an out parameter: a returned AVX vector would change the baseline ABI).
PF_AI void Load(V4* v, const double* p) { *v = *reinterpret_cast<const V4u*>(p); }

// An entry from its four lane sums and the samples after the last full block of 4, in the
// order of gram.h: (L0 + L2) and (L1 + L3), each with one of the two remaining products if
// n mod 4 >= 2, their sum, then the odd last product.
PF_AI double FinishEntry(double L0, double L1, double L2, double L3, const double* a,
                         const double* b, Eigen::Index n) {
  const Eigen::Index m4 = n / 4 * 4;
  const Eigen::Index rest = n - m4;
  double c0 = L0 + L2;
  double c1 = L1 + L3;
  if (rest >= 2) {
    c0 += a[m4] * b[m4];
    c1 += a[m4 + 1] * b[m4 + 1];
  }
  double r = c0 + c1;
  if (rest % 2 == 1) r += a[n - 1] * b[n - 1];
  return r;
}

// Entries (i0 + ti, j0 + tj), ti < TI, tj < TJ, of J^T J in the order of gram.h, n >= 4;
// written to gram where i >= j.
template <int TI, int TJ>
PF_AI void Tile(const double* J, Eigen::Index n, Eigen::Index i0, Eigen::Index j0,
                double* gram, Eigen::Index P) {
  const double* a[TI];
  const double* b[TJ];
  _Pragma("GCC unroll 4")
  for (int ti = 0; ti < TI; ++ti) a[ti] = J + (i0 + ti) * n;
  _Pragma("GCC unroll 4")
  for (int tj = 0; tj < TJ; ++tj) b[tj] = J + (j0 + tj) * n;
  V4 acc[TI][TJ];
  {
    V4 av[TI];
    _Pragma("GCC unroll 4")
    for (int ti = 0; ti < TI; ++ti) Load(&av[ti], a[ti]);
    _Pragma("GCC unroll 4")
    for (int tj = 0; tj < TJ; ++tj) {
      V4 bv;
      Load(&bv, b[tj]);
      _Pragma("GCC unroll 4")
      for (int ti = 0; ti < TI; ++ti) acc[ti][tj] = av[ti] * bv;
    }
  }
  const Eigen::Index m4 = n / 4 * 4;
  for (Eigen::Index s = 4; s < m4; s += 4) {
    V4 av[TI];
    _Pragma("GCC unroll 4")
    for (int ti = 0; ti < TI; ++ti) Load(&av[ti], a[ti] + s);
    _Pragma("GCC unroll 4")
    for (int tj = 0; tj < TJ; ++tj) {
      V4 bv;
      Load(&bv, b[tj] + s);
      _Pragma("GCC unroll 4")
      for (int ti = 0; ti < TI; ++ti) acc[ti][tj] += av[ti] * bv;
    }
  }
  _Pragma("GCC unroll 4")
  for (int tj = 0; tj < TJ; ++tj) {
    _Pragma("GCC unroll 4")
    for (int ti = 0; ti < TI; ++ti) {
      if (i0 + ti < j0 + tj) continue;
      const V4 L = acc[ti][tj];
      gram[(i0 + ti) + (j0 + tj) * P] = FinishEntry(L[0], L[1], L[2], L[3], a[ti], b[tj], n);
    }
  }
}

// The 4-column block starting at j0 (TJ columns), rows i >= j0, in tiles of 3 rows.
template <int TJ>
PF_AI void Block(const double* J, Eigen::Index n, Eigen::Index P, Eigen::Index j0,
                 double* gram) {
  Eigen::Index i0 = j0;
  for (; i0 + 3 <= P; i0 += 3) Tile<3, TJ>(J, n, i0, j0, gram, P);
  if (P - i0 == 2) Tile<2, TJ>(J, n, i0, j0, gram, P);
  if (P - i0 == 1) Tile<1, TJ>(J, n, i0, j0, gram, P);
}

PF_AI void BlockAny(const double* J, Eigen::Index n, Eigen::Index P, Eigen::Index j0,
                    double* gram) {
  switch (std::min<Eigen::Index>(4, P - j0)) {
    case 4:
      return Block<4>(J, n, P, j0, gram);
    case 3:
      return Block<3>(J, n, P, j0, gram);
    case 2:
      return Block<2>(J, n, P, j0, gram);
    default:
      return Block<1>(J, n, P, j0, gram);
  }
}

void BlockBaseline(const double* J, Eigen::Index n, Eigen::Index P, Eigen::Index j0,
                   double* gram) {
  BlockAny(J, n, P, j0, gram);
}

#if defined(__x86_64__) || defined(__i386__)
__attribute__((target("avx2"))) void BlockAvx2(const double* J, Eigen::Index n, Eigen::Index P,
                                               Eigen::Index j0, double* gram) {
  BlockAny(J, n, P, j0, gram);
}

// The AVX-512 path: the same lane sums, two entries per 8-double vector. Lanes 0-3 hold the
// four lane sums of entry (i, j), lanes 4-7 those of entry (i, j + 1): column i's 4 samples
// are duplicated into both halves, columns j and j + 1 fill one half each. Every lane still
// adds its own products in sample order, so each entry gets exactly the bits of Tile.
typedef double V8 __attribute__((vector_size(64)));

// (Out parameters, as Load: a returned 512-bit vector would change the baseline ABI.)
PF_AI void Dup(V8* out, const double* p) {
  V4 v;
  Load(&v, p);
  *out = __builtin_shufflevector(v, v, 0, 1, 2, 3, 0, 1, 2, 3);
}

PF_AI void Pair(V8* out, const double* p, const double* q) {
  V4 v, w;
  Load(&v, p);
  Load(&w, q);
  *out = __builtin_shufflevector(v, w, 0, 1, 2, 3, 4, 5, 6, 7);
}

// Entries (i0 + ti, j0 + tj), ti < TI, tj < TJ, as Tile; an odd TJ pairs its last column with
// itself (the copy is not written).
template <int TI, int TJ>
PF_AI void TilePairs(const double* J, Eigen::Index n, Eigen::Index i0, Eigen::Index j0,
                     double* gram, Eigen::Index P) {
  constexpr int TP = (TJ + 1) / 2;
  const double* a[TI];
  const double* b[2 * TP];
  _Pragma("GCC unroll 8")
  for (int ti = 0; ti < TI; ++ti) a[ti] = J + (i0 + ti) * n;
  _Pragma("GCC unroll 4")
  for (int t = 0; t < 2 * TP; ++t) b[t] = J + (j0 + std::min(t, TJ - 1)) * n;
  V8 acc[TI][TP];
  {
    V8 av[TI];
    _Pragma("GCC unroll 8")
    for (int ti = 0; ti < TI; ++ti) Dup(&av[ti], a[ti]);
    _Pragma("GCC unroll 2")
    for (int tp = 0; tp < TP; ++tp) {
      V8 bv;
      Pair(&bv, b[2 * tp], b[2 * tp + 1]);
      _Pragma("GCC unroll 8")
      for (int ti = 0; ti < TI; ++ti) acc[ti][tp] = av[ti] * bv;
    }
  }
  const Eigen::Index m4 = n / 4 * 4;
  for (Eigen::Index s = 4; s < m4; s += 4) {
    V8 av[TI];
    _Pragma("GCC unroll 8")
    for (int ti = 0; ti < TI; ++ti) Dup(&av[ti], a[ti] + s);
    _Pragma("GCC unroll 2")
    for (int tp = 0; tp < TP; ++tp) {
      V8 bv;
      Pair(&bv, b[2 * tp] + s, b[2 * tp + 1] + s);
      _Pragma("GCC unroll 8")
      for (int ti = 0; ti < TI; ++ti) acc[ti][tp] += av[ti] * bv;
    }
  }
  _Pragma("GCC unroll 4")
  for (int tj = 0; tj < TJ; ++tj) {
    _Pragma("GCC unroll 8")
    for (int ti = 0; ti < TI; ++ti) {
      if (i0 + ti < j0 + tj) continue;
      const V8 L = acc[ti][tj / 2];
      const int h = 4 * (tj % 2);
      gram[(i0 + ti) + (j0 + tj) * P] =
          FinishEntry(L[h + 0], L[h + 1], L[h + 2], L[h + 3], a[ti], b[tj], n);
    }
  }
}

// Block with the pair tiles, 6 rows at a time (12 accumulators of the 32 registers).
template <int TJ>
PF_AI void BlockPairs(const double* J, Eigen::Index n, Eigen::Index P, Eigen::Index j0,
                      double* gram) {
  Eigen::Index i0 = j0;
  for (; i0 + 6 <= P; i0 += 6) TilePairs<6, TJ>(J, n, i0, j0, gram, P);
  switch (P - i0) {
    case 5:
      return TilePairs<5, TJ>(J, n, i0, j0, gram, P);
    case 4:
      return TilePairs<4, TJ>(J, n, i0, j0, gram, P);
    case 3:
      return TilePairs<3, TJ>(J, n, i0, j0, gram, P);
    case 2:
      return TilePairs<2, TJ>(J, n, i0, j0, gram, P);
    case 1:
      return TilePairs<1, TJ>(J, n, i0, j0, gram, P);
    default:
      return;
  }
}

__attribute__((target("avx2,avx512f"))) void BlockAvx512(const double* J, Eigen::Index n,
                                                        Eigen::Index P, Eigen::Index j0,
                                                        double* gram) {
  switch (std::min<Eigen::Index>(4, P - j0)) {
    case 4:
      return BlockPairs<4>(J, n, P, j0, gram);
    case 3:
      return BlockPairs<3>(J, n, P, j0, gram);
    case 2:
      return BlockPairs<2>(J, n, P, j0, gram);
    default:
      return BlockPairs<1>(J, n, P, j0, gram);
  }
}
#endif

}  // namespace

double GramEntryReference(const double* a, const double* b, Eigen::Index n) {
  PF_CHECK(n >= 1);
  if (n < 4) {
    double r = a[0] * b[0];
    if (n >= 2) r = r + a[1] * b[1];
    if (n == 3) r = r + a[2] * b[2];
    return r;
  }
  double L[4];
  for (int r = 0; r < 4; ++r) L[r] = a[r] * b[r];
  const Eigen::Index m4 = n / 4 * 4;
  for (Eigen::Index s = 4; s < m4; s += 4) {
    for (int r = 0; r < 4; ++r) L[r] = L[r] + a[s + r] * b[s + r];
  }
  double c0 = L[0] + L[2];
  double c1 = L[1] + L[3];
  if (n - m4 >= 2) {
    c0 = c0 + a[m4] * b[m4];
    c1 = c1 + a[m4 + 1] * b[m4 + 1];
  }
  double result = c0 + c1;
  if ((n - m4) % 2 == 1) result = result + a[n - 1] * b[n - 1];
  return result;
}

void LowerGram(const Eigen::MatrixXd& J, Eigen::MatrixXd* gram, int threads, VectorIsa max_isa) {
  const Eigen::Index n = J.rows();
  const Eigen::Index P = J.cols();
  gram->setZero(P, P);
  if (P == 0 || n == 0) return;
  double* out = gram->data();
  const double* data = J.data();
  if (n < 4) {
    for (Eigen::Index j = 0; j < P; ++j) {
      for (Eigen::Index i = j; i < P; ++i) {
        out[i + j * P] = GramEntryReference(data + i * n, data + j * n, n);
      }
    }
    return;
  }
  const std::int64_t blocks = (P + 3) / 4;
  const VectorIsa isa = BestVectorIsa(max_isa);
  ParallelFor(0, blocks, threads, [&](std::int64_t blk) {
    const Eigen::Index j0 = static_cast<Eigen::Index>(blk) * 4;
#if defined(__x86_64__) || defined(__i386__)
    if (isa == VectorIsa::kAvx512) return BlockAvx512(data, n, P, j0, out);
    if (isa == VectorIsa::kAvx2) return BlockAvx2(data, n, P, j0, out);
#endif
    (void)isa;
    BlockBaseline(data, n, P, j0, out);
  });
}

}  // namespace internal
}  // namespace powerflex
