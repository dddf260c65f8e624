#pragma once
// What the CPU offers, asked once per process (private to core/src): the kernels with a
// run-time chosen vector path (gram.cc, fit_kernel.cc, mlp_float.cc) read it here.

namespace powerflex {
namespace internal {

#if defined(__x86_64__) || defined(__i386__)
inline bool CpuHasAvx2() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
  }();
  return has;
}
inline bool CpuHasAvx2Fma() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0 && __builtin_cpu_supports("fma") != 0;
  }();
  return has;
}
inline bool CpuHasAvx512f() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0 && __builtin_cpu_supports("avx512f") != 0;
  }();
  return has;
}
#else
inline bool CpuHasAvx2() { return false; }
inline bool CpuHasAvx2Fma() { return false; }
inline bool CpuHasAvx512f() { return false; }
#endif

}  // namespace internal
}  // namespace powerflex
