// What the CPU running fovea can do, asked once: the kernels compiled for more than the build's baseline
// (target clones) are chosen with it at run time.
#pragma once

namespace fovea {

/// Whether this CPU has AVX2 (x86-64 only; false elsewhere). Checked once, then a load.
inline bool cpuHasAvx2() {
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
#else
  return false;
#endif
}

}  // namespace fovea
