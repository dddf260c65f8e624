#pragma once
// FastTanh on 32-byte vectors of lanes (mlp_float.h states its error): private to core/src,
// shared by the SIMD networks of the Bellman-target kernel (mlp_float.cc) and the fit kernel
// of the trainer (fit_kernel.cc). Every step is a lane-wise IEEE operation, so a lane's value
// does not depend on the other lanes; whether a * b + c contracts to one FMA is decided by the
// including file's target and -ffp-contract.

#include <cstdint>

namespace powerflex {
namespace internal {
// Internal linkage on purpose: each including file compiles these for its own targets and
// contraction rule, and no copy may be shared between files at link time.
namespace {

#ifndef PF_AI
#define PF_AI inline __attribute__((always_inline))
#endif

// GCC/Clang vector extensions, 32 bytes: 8 floats or 4 doubles, one candidate per lane. On
// the baseline target a vector op is two SSE ops; under target("avx2,fma") one AVX op, and
// a * b + c contracts to one FMA. With each type its FastTanh constants (mlp_float.h).
template <typename T>
struct Simd;
template <>
struct Simd<float> {
  static constexpr int kLanes32 = 8;
  typedef float V __attribute__((vector_size(32)));
  typedef std::int32_t VI __attribute__((vector_size(32)));
  static constexpr float kClamp = 9.0f;  // tanh(9) = 1 - 3e-8
  static constexpr float kLog2e = 1.44269504088896341f;
  static constexpr float kLn2Hi = 0.693145751953125f;  // ln 2 rounded to 16 bits: n * hi exact
  static constexpr float kLn2Lo = 1.42860682030941723e-6f;
  static constexpr float kRoundMagic = 12582912.0f;  // 1.5 * 2^23: t + magic rounds t
  static constexpr int kDegree = 6;                  // of the Taylor polynomial of exp(r)
  static constexpr int kExponentBias = 127;
  static constexpr int kMantissaBits = 23;
};
template <>
struct Simd<double> {
  static constexpr int kLanes32 = 4;
  typedef double V __attribute__((vector_size(32)));
  typedef std::int64_t VI __attribute__((vector_size(32)));
  static constexpr double kClamp = 19.0;  // 1 - tanh(19) = 6.3e-17: below half an ulp of 1
  static constexpr double kLog2e = 1.4426950408889634;
  static constexpr double kLn2Hi = 6.93147180369123816490e-01;  // fdlibm's split: n * hi exact
  static constexpr double kLn2Lo = 1.90821492927058770002e-10;
  static constexpr double kRoundMagic = 6755399441055744.0;  // 1.5 * 2^52
  static constexpr int kDegree = 13;
  static constexpr int kExponentBias = 1023;
  static constexpr int kMantissaBits = 52;
};

// 1 / k!, rounded once (k! is exact in T for the degrees used).
template <typename T>
constexpr T InvFactorial(int k) {
  T f = 1;
  for (int i = 2; i <= k; ++i) f *= static_cast<T>(i);
  return static_cast<T>(1) / f;
}

// tanh in place on a vector (see mlp_float.h): x clamped, e = exp(2x) by the Cody-Waite
// reduction 2x = n ln2 + r and Horner's rule on the Taylor polynomial of exp(r), then
// (e - 1) / (e + 1). Every step is a lane-wise IEEE operation.
// V: a vector of T of any width (Simd<T>::V, or 64 bytes under AVX-512), VI: the integer
// vector of the same lanes.
template <typename T, typename V, typename VI>
PF_AI void VTanhOf(V& x) {
  using S = Simd<T>;
  const V hi = V{} + S::kClamp;
  const V lo = V{} - S::kClamp;
  x = x > hi ? hi : x;
  x = x < lo ? lo : x;
  const V y = x + x;
  const V t = y * S::kLog2e + S::kRoundMagic;
  const V n = t - S::kRoundMagic;
  V r = y - n * S::kLn2Hi;
  r = r - n * S::kLn2Lo;
  V p = r * InvFactorial<T>(S::kDegree) + InvFactorial<T>(S::kDegree - 1);
#pragma GCC unroll 16
  for (int k = S::kDegree - 2; k >= 0; --k) p = p * r + InvFactorial<T>(k);
  // 2^n from the integer in t's low mantissa bits: (n + bias) << mantissa bits.
  const V magic = V{} + S::kRoundMagic;
  const VI ni = __builtin_bit_cast(VI, t) - __builtin_bit_cast(VI, magic);
  const VI bits = (ni + S::kExponentBias) << S::kMantissaBits;
  const V e = p * __builtin_bit_cast(V, bits);
  x = (e - T{1}) / (e + T{1});
}

template <typename T>
PF_AI void VTanh(typename Simd<T>::V& x) {
  VTanhOf<T, typename Simd<T>::V, typename Simd<T>::VI>(x);
}

}  // namespace
}  // namespace internal
}  // namespace powerflex
