// Tests for the robot heading a recording writes: robot_orientation_set's yaw carried to a frame's capture by
// its yaw rate, and nothing for a sample that cannot be placed in time.
#include "fovea/fw/nt4/robot_heading.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

using namespace fovea::fw::nt4;

namespace {

// A sample stamped at server time `server_us`: [yaw, rate, 0, 0, 0, 0] (count 6, as robot code sends it).
InputSlot::Sample orientation(double yaw_deg, double rate_deg_s, std::int64_t server_us, std::uint8_t count = 6) {
  InputSlot::Sample s;
  s.values[0] = yaw_deg;
  s.values[1] = rate_deg_s;
  s.count = count;
  s.server_time_us = server_us;
  s.valid = true;
  return s;
}

constexpr std::int64_t kOffsetUs = 5'000'000;  // server = local + 5 s
constexpr std::int64_t kMaxGapUs = 100'000;

}  // namespace

TEST_CASE("The robot heading at a capture is the sample's yaw carried by its rate", "[fw][nt4]") {
  // Sample taken at local time 1 s (server 6 s), turning 90 deg/s.
  const InputSlot::Sample s = orientation(30.0, 90.0, 6'000'000);
  SECTION("a capture 20 ms after the sample: 1.8 deg further") {
    const auto yaw = headingAtCaptureDeg(s, kOffsetUs, 1'020'000, kMaxGapUs);
    REQUIRE(yaw);
    CHECK(*yaw == Approx(31.8).margin(1e-12));
  }
  SECTION("a capture before the sample (it came in after the exposure started): carried back") {
    const auto yaw = headingAtCaptureDeg(s, kOffsetUs, 990'000, kMaxGapUs);
    REQUIRE(yaw);
    CHECK(*yaw == Approx(29.1).margin(1e-12));
  }
  SECTION("unwrapped headings stay unwrapped") {
    const auto yaw = headingAtCaptureDeg(orientation(359.5, 100.0, 6'000'000), kOffsetUs, 1'010'000, kMaxGapUs);
    REQUIRE(yaw);
    CHECK(*yaw == Approx(360.5).margin(1e-12));
  }
  SECTION("a scalar (no rate) or a rate of 0: the sample's yaw") {
    CHECK(headingAtCaptureDeg(orientation(30.0, 90.0, 6'000'000, 1), kOffsetUs, 1'050'000, kMaxGapUs) == 30.0);
    CHECK(headingAtCaptureDeg(orientation(30.0, 0.0, 6'000'000), kOffsetUs, 1'050'000, kMaxGapUs) == 30.0);
  }
  SECTION("at the gap's limit still a heading; beyond it, either way, none") {
    CHECK(headingAtCaptureDeg(s, kOffsetUs, 1'100'000, kMaxGapUs).has_value());
    CHECK(headingAtCaptureDeg(s, kOffsetUs, 900'000, kMaxGapUs).has_value());
    CHECK_FALSE(headingAtCaptureDeg(s, kOffsetUs, 1'100'001, kMaxGapUs));
    CHECK_FALSE(headingAtCaptureDeg(s, kOffsetUs, 899'999, kMaxGapUs));
  }
  SECTION("the clock offset decides where the sample is: without it the sample is 5 s off") {
    CHECK_FALSE(headingAtCaptureDeg(s, 0, 1'020'000, kMaxGapUs));
  }
}

TEST_CASE("No robot heading from a sample that cannot be trusted", "[fw][nt4]") {
  CHECK_FALSE(headingAtCaptureDeg(InputSlot::Sample{}, kOffsetUs, 1'000'000, kMaxGapUs));  // none received
  InputSlot::Sample empty = orientation(30.0, 0.0, 6'000'000);
  empty.count = 0;  // an empty array
  CHECK_FALSE(headingAtCaptureDeg(empty, kOffsetUs, 1'000'000, kMaxGapUs));
  // No server time: it cannot be placed against the capture.
  CHECK_FALSE(headingAtCaptureDeg(orientation(30.0, 0.0, 0), kOffsetUs, 1'000'000, kMaxGapUs));
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  CHECK_FALSE(headingAtCaptureDeg(orientation(nan, 0.0, 6'000'000), kOffsetUs, 1'000'000, kMaxGapUs));
  CHECK_FALSE(headingAtCaptureDeg(orientation(inf, 0.0, 6'000'000), kOffsetUs, 1'000'000, kMaxGapUs));
  CHECK_FALSE(headingAtCaptureDeg(orientation(30.0, nan, 6'000'000), kOffsetUs, 1'000'000, kMaxGapUs));
}
