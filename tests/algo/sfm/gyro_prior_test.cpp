// The gyro's rotation prior (gyro_prior.hpp): the camera's turn from two robot headings and the mounting,
// checked against poses composed the long way; headings carried to the capture times of frames that the
// samples do not line up with.
#include "fovea/algo/sfm/stream/gyro_prior.hpp"

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cmath>

#include "fovea/algo/geometry/conventions.hpp"

namespace fovea::sfm::stream {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

geo::Pose3d robotAt(double yaw_rad, double x_m, double y_m) {
  return geo::Pose3d(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                     Eigen::Vector3d(x_m, y_m, 0));
}

double angleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

}  // namespace

TEST_CASE("the camera's turn from two robot headings is the composed poses' relative rotation", "[algo][sfm][stream]") {
  // A camera pitched down, turned sideways and rolled on the robot, as the sim's mounting convention gives it.
  const geo::Pose3d T_robot_camera = geo::T_robot_cameraFromMount(0.3, 0.1, 0.5, 5 * kDeg, 15 * kDeg, 80 * kDeg);
  struct Case {
    double yaw0_deg, yaw1_deg;
  };
  for (const Case c : {Case{10, 14.7}, Case{179, -179}, Case{-170, 175}, Case{30, 30}, Case{540, 545}}) {
    CAPTURE(c.yaw0_deg, c.yaw1_deg);
    const geo::Pose3d T_field_camera0 = robotAt(c.yaw0_deg * kDeg, 1, 2) * T_robot_camera;
    const geo::Pose3d T_field_camera1 = robotAt(c.yaw1_deg * kDeg, 1.1, 2.05) * T_robot_camera;
    // A field direction in camera 0's coordinates to camera 1's: R_camera1_field * R_field_camera0.
    const Eigen::Matrix3d expected = T_field_camera1.R.transpose() * T_field_camera0.R;
    const Eigen::Matrix3d got = cameraRotationFromYaw(T_robot_camera.R, c.yaw0_deg * kDeg, c.yaw1_deg * kDeg);
    CHECK(angleBetween(got, expected) < 1e-12);
    // And the turn's size is the heading change's, wrapped.
    const double turn = std::abs(std::remainder(c.yaw1_deg - c.yaw0_deg, 360.0)) * kDeg;
    CHECK(Eigen::AngleAxisd(got).angle() == Approx(turn).margin(1e-12));
  }
}

TEST_CASE("gyro turns carry each heading sample to the frame's capture time", "[algo][sfm][stream]") {
  const Eigen::Matrix3d R_robot_camera = geo::T_robot_cameraFromMount(0.0, 0.0, 0.5, 0.0, 10 * kDeg, 0.0).R;
  const double rate = 140 * kDeg / 1e6;  // a whip turn, rad per microsecond
  auto yawAt = [&](std::int64_t t_us) { return 3.0 + rate * static_cast<double>(t_us); };  // crosses +-pi

  SECTION("50 Hz samples, 30 fps frames: the turn per frame is the true one") {
    GyroTurns turns(100'000);
    Eigen::Matrix3d R;
    int known = 0;
    for (int f = 0; f < 60; ++f) {
      const std::int64_t capture_us = 1'000'000 + f * 33'333;
      // The newest sample at capture: 50 Hz, 7 ms out of phase with the frames, 3 ms of transport.
      const std::int64_t sample_us = (capture_us - 3'000 - 7'000) / 20'000 * 20'000 + 7'000;
      const bool ok = turns.next(R_robot_camera, capture_us, true, yawAt(sample_us), sample_us, R);
      CAPTURE(f);
      if (f == 0) {
        CHECK_FALSE(ok);  // no previous frame
        continue;
      }
      REQUIRE(ok);
      ++known;
      const Eigen::Matrix3d truth =
          cameraRotationFromYaw(R_robot_camera, yawAt(capture_us - 33'333), yawAt(capture_us));
      // The first turn is from a frame whose heading had no rate yet (one sample seen): off by the rate times
      // its sample's age; every later one is exact (a constant rate).
      CHECK(angleBetween(R, truth) < (f == 1 ? 140 * kDeg * 0.02 : 1e-9));
    }
    CHECK(known == 59);
  }

  SECTION("stale, missing or future samples give no turn, and the next frame none either") {
    GyroTurns turns(50'000);
    Eigen::Matrix3d R;
    CHECK_FALSE(turns.next(R_robot_camera, 1'000'000, true, yawAt(1'000'000), 1'000'000, R));
    CHECK(turns.next(R_robot_camera, 1'033'333, true, yawAt(1'033'333), 1'033'333, R));
    // The feed stops: its last sample ages past 50 ms.
    CHECK(turns.next(R_robot_camera, 1'066'666, true, yawAt(1'033'333), 1'033'333, R));        // 33 ms old: carried
    CHECK_FALSE(turns.next(R_robot_camera, 1'100'000, true, yawAt(1'033'333), 1'033'333, R));  // 67 ms: no
    // It comes back: one frame to have a heading again, the next has its turn.
    CHECK_FALSE(turns.next(R_robot_camera, 1'133'333, true, yawAt(1'133'333), 1'133'333, R));
    CHECK(turns.next(R_robot_camera, 1'166'666, true, yawAt(1'166'666), 1'166'666, R));
    CHECK(angleBetween(R, cameraRotationFromYaw(R_robot_camera, yawAt(1'133'333), yawAt(1'166'666))) < 1e-9);
    // No sample at all (the robot does not publish one), then a sample stamped far after the capture.
    CHECK_FALSE(turns.next(R_robot_camera, 1'200'000, false, 0, 0, R));
    CHECK_FALSE(turns.next(R_robot_camera, 1'233'333, true, yawAt(1'233'333), 1'233'333, R));
    CHECK(turns.next(R_robot_camera, 1'266'666, true, yawAt(1'266'666), 1'266'666, R));
    CHECK_FALSE(turns.next(R_robot_camera, 1'300'000, true, yawAt(1'400'000), 1'400'000, R));
  }

  SECTION("a heading that jumps faster than a robot turns (a gyro re-zeroed) gives no turn, and no rate from it") {
    GyroTurns turns(100'000, 720 * kDeg);  // 24 deg between frames 33 ms apart
    Eigen::Matrix3d R;
    double offset = 0;
    auto feed = [&](int f) {
      const std::int64_t t_us = 1'000'000 + f * 33'333;
      return turns.next(R_robot_camera, t_us, true, yawAt(t_us) + offset, t_us, R);
    };
    CHECK_FALSE(feed(0));
    REQUIRE(feed(1));
    offset = -90 * kDeg;  // the robot code zeroes its gyro mid-turn
    CHECK_FALSE(feed(2));
    // The next frames turn again at the true rate, not carried on at the jump's.
    for (int f = 3; f < 6; ++f) {
      REQUIRE(feed(f));
      const std::int64_t t_us = 1'000'000 + f * 33'333;
      CHECK(angleBetween(R, cameraRotationFromYaw(R_robot_camera, yawAt(t_us - 33'333), yawAt(t_us))) < 1e-9);
    }
    // A fast turn within the limit is a turn: 600 deg/s.
    GyroTurns fast(100'000, 720 * kDeg);
    CHECK_FALSE(fast.next(R_robot_camera, 0, true, 0, 0, R));
    REQUIRE(fast.next(R_robot_camera, 33'333, true, 20 * kDeg, 33'333, R));
    CHECK(Eigen::AngleAxisd(R).angle() == Approx(20 * kDeg));
    // Two frames with the same capture time cannot say how fast it turned.
    CHECK_FALSE(fast.next(R_robot_camera, 33'333, true, 21 * kDeg, 33'333, R));
  }
}

}  // namespace fovea::sfm::stream

namespace fovea::sfm::stream {

TEST_CASE("a heading track carries the newest sample at the rate of the last two, within its age",
          "[algo][sfm][stream]") {
  HeadingTrack track(100'000, 720 * kDeg);
  double yaw = 0;
  CHECK_FALSE(track.at(0, yaw));  // no sample yet
  track.offer(10 * kDeg, 1'000'000);
  REQUIRE(track.at(1'050'000, yaw));
  CHECK(yaw == Approx(10 * kDeg));    // one sample: no rate, held
  track.offer(12 * kDeg, 1'020'000);  // 100 deg/s
  REQUIRE(track.at(1'050'000, yaw));
  CHECK(yaw == Approx(15 * kDeg).margin(1e-12));
  REQUIRE(track.at(1'010'000, yaw));  // before the newest sample: carried back
  CHECK(yaw == Approx(11 * kDeg).margin(1e-12));
  track.offer(12 * kDeg, 1'020'000);  // the same sample again changes nothing
  REQUIRE(track.at(1'050'000, yaw));
  CHECK(yaw == Approx(15 * kDeg).margin(1e-12));
  // Within 100 ms of the newest sample either way, not beyond.
  CHECK(track.at(1'120'000, yaw));
  CHECK(track.at(920'000, yaw));
  CHECK_FALSE(track.at(1'120'001, yaw));
  CHECK_FALSE(track.at(919'999, yaw));
  // Unwrapped headings stay unwrapped; the rate wraps: 359 -> 361 deg reads as 2 deg in 20 ms.
  HeadingTrack unwrapped(100'000);
  unwrapped.offer(359 * kDeg, 0);
  unwrapped.offer(361 * kDeg, 20'000);
  REQUIRE(unwrapped.at(30'000, yaw));
  CHECK(yaw == Approx(362 * kDeg).margin(1e-12));
  // A jump faster than 720 deg/s (a re-zeroed gyro) gives no rate: the newest heading is held.
  track.offer(-80 * kDeg, 1'040'000);
  REQUIRE(track.at(1'060'000, yaw));
  CHECK(yaw == Approx(-80 * kDeg).margin(1e-12));
  // A sample pair further apart than the age says nothing about the rate now.
  HeadingTrack sparse(50'000);
  sparse.offer(0, 0);
  sparse.offer(10 * kDeg, 60'000);
  REQUIRE(sparse.at(70'000, yaw));
  CHECK(yaw == Approx(10 * kDeg).margin(1e-12));
}

}  // namespace fovea::sfm::stream
