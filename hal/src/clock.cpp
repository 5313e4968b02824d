// CLOCK_MONOTONIC (and CLOCK_REALTIME) read once per call; no allocation, no syscall on Linux with the vDSO.
#include "fovea/hal/clock.hpp"

#include <ctime>

namespace fovea::hal {

namespace {

std::int64_t clockUs(clockid_t clock) {
  timespec ts{};
  clock_gettime(clock, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1'000;
}

}  // namespace

std::int64_t monotonicUs() { return clockUs(CLOCK_MONOTONIC); }

std::int64_t realtimeUs() { return clockUs(CLOCK_REALTIME); }

}  // namespace fovea::hal
