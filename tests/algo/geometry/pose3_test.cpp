// Tests for fovea/algo/geometry/pose3.hpp: composition, inverse, quaternion order, against OpenCV's Rodrigues.
#include "fovea/algo/geometry/pose3.hpp"

#include <catch2/catch.hpp>
#include <opencv2/calib3d.hpp>
#include <random>

using fovea::geo::Pose3d;
using fovea::geo::Vec3;

namespace {
Pose3d randomPose(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Vec3<double> rvec(n(rng), n(rng), n(rng));
  const Vec3<double> t(n(rng), n(rng), n(rng));
  return Pose3d::fromRotationVector(rvec, t);
}
}  // namespace

TEST_CASE("T_a_c = T_a_b * T_b_c maps points through both frames", "[algo][geometry]") {
  std::mt19937 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Pose3d T_a_b = randomPose(rng);
    const Pose3d T_b_c = randomPose(rng);
    const Vec3<double> p_c(0.3 * i, -1.0, 2.0);
    const Vec3<double> via_b = T_a_b * (T_b_c * p_c);
    const Vec3<double> direct = (T_a_b * T_b_c) * p_c;
    REQUIRE((via_b - direct).norm() < 1e-12);
    const Pose3d T_b_a = T_a_b.inverse();
    REQUIRE(((T_b_a * T_a_b).matrix() - Eigen::Matrix4d::Identity()).norm() < 1e-12);
  }
}

TEST_CASE("Rotation vectors agree with cv::Rodrigues", "[algo][geometry]") {
  std::mt19937 rng(11);
  for (int i = 0; i < 100; ++i) {
    const Pose3d pose = randomPose(rng);
    const Vec3<double> rvec = pose.rotationVector();
    cv::Mat R_cv;
    cv::Rodrigues(cv::Vec3d(rvec.x(), rvec.y(), rvec.z()), R_cv);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) REQUIRE(R_cv.at<double>(r, c) == Approx(pose.R(r, c)).margin(1e-12));
  }
}

TEST_CASE("Quaternions are W, X, Y, Z with a non-negative W", "[algo][geometry]") {
  // 90 degrees about +Z: q = (cos 45, 0, 0, sin 45).
  const Pose3d yaw90 = Pose3d::fromRotationVector(Vec3<double>(0, 0, M_PI / 2), Vec3<double>::Zero());
  const auto q = yaw90.quaternionWxyz();
  CHECK(q[0] == Approx(std::sqrt(0.5)));
  CHECK(q[1] == Approx(0.0).margin(1e-15));
  CHECK(q[2] == Approx(0.0).margin(1e-15));
  CHECK(q[3] == Approx(std::sqrt(0.5)));
  // The same rotation given with the opposite sign comes back canonical.
  const Pose3d neg = Pose3d::fromQuaternion(-q[0], -q[1], -q[2], -q[3], Vec3<double>::Zero());
  CHECK(neg.quaternionWxyz()[0] > 0);
  CHECK((neg.R - yaw90.R).norm() < 1e-12);
  // A 180-degree turn about Z (WPILib's red-side tags, quaternion (0, 0, 0, 1)) sends +X to -X.
  const Pose3d turned = Pose3d::fromQuaternion(0, 0, 0, 1, Vec3<double>::Zero());
  CHECK((turned.R * Vec3<double>::UnitX() - Vec3<double>(-1, 0, 0)).norm() < 1e-12);
}

TEST_CASE("Rotation distance is the angle between rotations", "[algo][geometry]") {
  const Pose3d a = Pose3d::fromRotationVector(Vec3<double>(0, 0.1, 0), Vec3<double>::Zero());
  const Pose3d b = Pose3d::fromRotationVector(Vec3<double>(0, 0.35, 0), Vec3<double>::Zero());
  CHECK(fovea::geo::rotationDistanceRad(a, b) == Approx(0.25));
  CHECK(fovea::geo::rotationAngleRad<double>(Eigen::Matrix3d::Identity()) == Approx(0.0).margin(1e-12));
}

TEST_CASE("Pose3 casts between float and double", "[algo][geometry]") {
  std::mt19937 rng(3);
  const Pose3d pose = randomPose(rng);
  const fovea::geo::Pose3f f = pose.cast<float>();
  CHECK((f.cast<double>().matrix() - pose.matrix()).norm() < 1e-5);
}
