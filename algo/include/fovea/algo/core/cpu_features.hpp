// What the CPU running fovea can do, asked once: the kernels compiled for more than the build's baseline
// (target clones) are chosen with it at run time.
#pragma once

#include <cstdlib>

namespace fovea {

/// FOVEA_CPU_BASELINE set (to anything but "0") makes every kernel chosen at run time take its baseline build,
/// the one ARM runs: so that the x86 sanitizer builds check those loops too (docs/TESTING.md).
inline bool cpuBaselineForced() {
  static const bool forced = [] {
    const char* v = std::getenv("FOVEA_CPU_BASELINE");
    return v != nullptr && *v != '\0' && !(v[0] == '0' && v[1] == '\0');
  }();
  return forced;
}

/// Whether this CPU has AVX2 (x86-64 only; false elsewhere). Checked once, then a load.
inline bool cpuHasAvx2() {
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool has = __builtin_cpu_supports("avx2") && !cpuBaselineForced();
  return has;
#else
  return false;
#endif
}

}  // namespace fovea
