// Tests for the robot heading a recording writes: robot_orientation_set samples placed in the local clock, and
// nothing for a sample that cannot be placed (the heading at a capture is sfm::stream::HeadingTrack's,
// tests/algo/sfm/gyro_prior_test.cpp; end to end in tests/nt4/run_interop.py's record phase).
#include "fovea/fw/nt4/robot_heading.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "fovea/algo/geometry/units.hpp"

using namespace fovea::fw::nt4;

namespace {

// A sample stamped at server time `server_us`: [yaw, 0, ...] (count 6, as robot code sends it).
InputSlot::Sample orientation(double yaw_deg, std::int64_t server_us, std::uint8_t count = 6) {
  InputSlot::Sample s;
  s.values[0] = yaw_deg;
  s.count = count;
  s.server_time_us = server_us;
  s.valid = true;
  return s;
}

constexpr std::int64_t kOffsetUs = 5'000'000;  // server = local + 5 s

}  // namespace

TEST_CASE("A robot heading sample is placed in the local clock, in radians", "[fw][nt4]") {
  const auto placed = placeHeadingSample(orientation(-30.0, 6'020'000), kOffsetUs);
  REQUIRE(placed);
  CHECK(placed->local_us == 1'020'000);
  CHECK(placed->yaw_rad == Approx(-30.0 * fovea::geo::kRadPerDeg).margin(1e-15));
  // A scalar topic (one element) is a heading too; unwrapped values stay as sent.
  const auto scalar = placeHeadingSample(orientation(370.0, 6'000'000, 1), kOffsetUs);
  REQUIRE(scalar);
  CHECK(scalar->yaw_rad == Approx(370.0 * fovea::geo::kRadPerDeg).margin(1e-15));
}

TEST_CASE("No robot heading from a sample that cannot be placed or read", "[fw][nt4]") {
  CHECK_FALSE(placeHeadingSample(InputSlot::Sample{}, kOffsetUs));              // none received
  CHECK_FALSE(placeHeadingSample(orientation(30.0, 6'000'000, 0), kOffsetUs));  // an empty array
  CHECK_FALSE(placeHeadingSample(orientation(30.0, 0), kOffsetUs));             // no server time: not placeable
  CHECK_FALSE(placeHeadingSample(orientation(std::numeric_limits<double>::quiet_NaN(), 6'000'000), kOffsetUs));
  CHECK_FALSE(placeHeadingSample(orientation(std::numeric_limits<double>::infinity(), 6'000'000), kOffsetUs));
}
