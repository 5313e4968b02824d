// Counting heap allocations in tests: the proof behind every [nomalloc] test.
#pragma once

#include <cstdint>

namespace fovea::test {

/// How counting is scoped: the calling thread only (the usual case, immune to Catch2 and other threads), or
/// every thread (a daemon's frame loop spread over camera threads).
enum class AllocScope { kThisThread, kAllThreads };

/// Allocations seen while a guard was alive.
struct AllocCounts {
  std::uint64_t allocations = 0;  ///< malloc, calloc, realloc, aligned and posix_memalign, operator new
  std::uint64_t bytes = 0;        ///< bytes requested by those calls
};

/// Counts heap allocations from construction to `counts()`. It sees every allocation in the process's
/// allocator, including those made inside C libraries (libapriltag, OpenCV), because it hooks the malloc
/// family itself: glibc's documented malloc replacement in normal builds, the sanitizer allocator hooks under
/// AddressSanitizer. operator new ends in malloc, so it is counted too. Guards do not nest.
class AllocGuard {
 public:
  explicit AllocGuard(AllocScope scope = AllocScope::kThisThread);
  ~AllocGuard();
  AllocGuard(const AllocGuard&) = delete;
  AllocGuard& operator=(const AllocGuard&) = delete;

  [[nodiscard]] AllocCounts counts() const;

 private:
  AllocScope scope_;
};

/// True when the counting hooks are installed in this build (they always are in fovea's test binaries).
bool allocCountingActive();

}  // namespace fovea::test
