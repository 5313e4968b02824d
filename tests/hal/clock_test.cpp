// Tests for fovea/hal/clock.hpp: the process clock is monotonic and in microseconds.
#include "fovea/hal/clock.hpp"

#include <catch2/catch.hpp>
#include <thread>

TEST_CASE("monotonicUs never goes back and counts microseconds", "[hal][clock]") {
  const std::int64_t a = fovea::hal::monotonicUs();
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const std::int64_t b = fovea::hal::monotonicUs();
  CHECK(b - a >= 19000);
  CHECK(b - a < 2000000);
}
