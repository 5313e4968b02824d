// The process clock: CLOCK_MONOTONIC in microseconds, the time base of every capture timestamp in fovea.
#pragma once

#include <cstdint>

namespace fovea::hal {

/// Microseconds of CLOCK_MONOTONIC, the clock V4L2 stamps buffers with (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC).
[[nodiscard]] std::int64_t monotonicUs();
/// Microseconds of CLOCK_REALTIME: only to map stamps the kernel gives in wall time (SO_TIMESTAMPNS) to the above.
[[nodiscard]] std::int64_t realtimeUs();

}  // namespace fovea::hal
