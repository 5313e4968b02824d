// Tests pinning fovea's frame conventions: OpenCV vs WPILib camera axes, roll-pitch-yaw, mounts, Pose2.
#include "fovea/algo/geometry/conventions.hpp"

#include <catch2/catch.hpp>
#include <random>

using namespace fovea::geo;

namespace {
constexpr double kDeg = M_PI / 180.0;
bool near(const Vec3<double>& a, const Vec3<double>& b, double tol = 1e-12) { return (a - b).norm() < tol; }
}  // namespace

TEST_CASE("OpenCV camera axes map onto WPILib camera axes", "[algo][geometry]") {
  const Mat3<double> R = R_cameraWpi_camera<double>();
  CHECK(near(R * Vec3<double>(0, 0, 1), Vec3<double>(1, 0, 0)));   // optical axis -> forward
  CHECK(near(R * Vec3<double>(1, 0, 0), Vec3<double>(0, -1, 0)));  // image right -> right (-Y)
  CHECK(near(R * Vec3<double>(0, 1, 0), Vec3<double>(0, 0, -1)));  // image down -> down (-Z)
  CHECK(R.determinant() == Approx(1.0));
}

TEST_CASE("WPILib roll-pitch-yaw is extrinsic X, then Y, then Z", "[algo][geometry]") {
  // Yaw is counter-clockwise seen from above: +X turns toward +Y.
  CHECK(near(rotationFromRpy(0.0, 0.0, M_PI / 2) * Vec3<double>::UnitX(), Vec3<double>::UnitY()));
  // Positive pitch turns +X toward -Z (nose down).
  CHECK(near(rotationFromRpy(0.0, 30 * kDeg, 0.0) * Vec3<double>::UnitX(),
             Vec3<double>(std::cos(30 * kDeg), 0, -std::sin(30 * kDeg))));
  // Extrinsic order: roll 90 then yaw 90 sends +Y to +Z (roll), which yaw leaves alone.
  CHECK(near(rotationFromRpy(M_PI / 2, 0.0, M_PI / 2) * Vec3<double>::UnitY(), Vec3<double>::UnitZ()));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int i = 0; i < 200; ++i) {
    const Vec3<double> rpy(u(rng), u(rng), 2 * u(rng));
    const Vec3<double> back = rpyFromRotation(rotationFromRpy(rpy.x(), rpy.y(), rpy.z()));
    REQUIRE(near(back, rpy, 1e-9));
  }
}

TEST_CASE("A mount tilted up looks up and a mount yawed 90 degrees looks left", "[algo][geometry]") {
  const Pose3d up = T_robot_cameraFromMount(0.3, 0.0, 0.5, 0.0, -20 * kDeg, 0.0);
  const Vec3<double> axis = up.R * Vec3<double>(0, 0, 1);
  CHECK(near(axis, Vec3<double>(std::cos(20 * kDeg), 0, std::sin(20 * kDeg))));
  CHECK(near(up.t, Vec3<double>(0.3, 0.0, 0.5)));
  // Image "down" of an upright camera points mostly at the floor.
  CHECK((up.R * Vec3<double>(0, 1, 0)).z() < -0.9);
  const Pose3d left = T_robot_cameraFromMount(0.0, 0.3, 0.6, 0.0, 0.0, 90 * kDeg);
  CHECK(near(left.R * Vec3<double>(0, 0, 1), Vec3<double>::UnitY()));
  CHECK(near(left.R * Vec3<double>(1, 0, 0), Vec3<double>::UnitX()));  // its image right is the robot's front
}

TEST_CASE("T_field_robot = T_field_camera * T_camera_robot recovers the robot", "[algo][geometry]") {
  const Pose3d T_field_robot(rotationFromRpy(0.0, 0.0, 0.7), Vec3<double>(4.0, 2.0, 0.0));
  const Pose3d T_robot_camera = T_robot_cameraFromMount(0.25, -0.1, 0.45, 0.0, -15 * kDeg, 10 * kDeg);
  const Pose3d T_field_camera = T_field_robot * T_robot_camera;
  const Pose3d back = T_field_camera * T_robot_camera.inverse();
  CHECK((back.matrix() - T_field_robot.matrix()).norm() < 1e-12);
  const Pose2<double> p = toPose2(back);
  CHECK(p.x_m == Approx(4.0));
  CHECK(p.y_m == Approx(2.0));
  CHECK(p.theta_rad == Approx(0.7));
}

TEST_CASE("Angles wrap into the half-open range from -pi to pi", "[algo][geometry]") {
  CHECK(wrapAngleRad(3 * M_PI) == Approx(M_PI));
  CHECK(wrapAngleRad(-M_PI) == Approx(M_PI));
  CHECK(wrapAngleRad(0.5) == Approx(0.5));
  CHECK(wrapAngleRad(-7.0) == Approx(-7.0 + 2 * M_PI));
}
