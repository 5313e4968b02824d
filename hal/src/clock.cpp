// CLOCK_MONOTONIC read once per call; no allocation, no syscall on Linux with the vDSO.
#include "fovea/hal/clock.hpp"

#include <ctime>

namespace fovea::hal {

std::int64_t monotonicUs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1'000;
}

}  // namespace fovea::hal
