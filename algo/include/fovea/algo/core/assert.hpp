// FOVEA_ASSERT: checks of invariants (bugs, not bad input), compiled in when FOVEA_ENABLE_ASSERTS is set.
#pragma once

#include <cstdio>
#include <cstdlib>

namespace fovea::detail {

/// Reports a broken invariant and stops: an invariant that does not hold is a bug, and going on would
/// produce a silent wrong answer.
[[noreturn]] inline void assertFailed(const char* condition, const char* message, const char* file, int line) {
  std::fprintf(stderr, "fovea: invariant broken at %s:%d: %s (%s)\n", file, line, message, condition);
  std::abort();
}

}  // namespace fovea::detail

#if defined(FOVEA_ENABLE_ASSERTS) && FOVEA_ENABLE_ASSERTS
#define FOVEA_ASSERT(condition, message)                                                    \
  do {                                                                                      \
    if (!(condition)) ::fovea::detail::assertFailed(#condition, message, __FILE__, __LINE__); \
  } while (false)
#else
#define FOVEA_ASSERT(condition, message) \
  do {                                   \
    (void)sizeof(condition);             \
  } while (false)
#endif
