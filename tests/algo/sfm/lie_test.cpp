// Tests for fovea/algo/sfm/lie.hpp: SO(3)/SE(3) exponentials against Eigen's AngleAxis and series limits.
#include "fovea/algo/sfm/lie.hpp"

#include <catch2/catch.hpp>
#include <random>

using fovea::sfm::Vec3;
using fovea::sfm::Vec6;

TEST_CASE("so3Exp agrees with Eigen AngleAxis and so3Log inverts it", "[algo][sfm]") {
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const double x = n(rng);
    const double y = n(rng);
    const double z = n(rng);
    // Angles from 1e-9 to ~1.5 rad: both sides of the series switch.
    const double scale = std::pow(10.0, -9.0 + 9.0 * (i % 10) / 9.0) * 0.9;
    const Vec3<double> w = Vec3<double>(x, y, z).normalized() * scale;
    const Eigen::Matrix3d ref = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
    const Eigen::Matrix3d R = fovea::sfm::so3Exp<double>(w);
    REQUIRE((R - ref).norm() < 1e-13);
    REQUIRE((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-13);
    if (scale > 1e-6) REQUIRE((fovea::sfm::so3Log<double>(R) - w).norm() < 1e-12);
  }
}

TEST_CASE("se3Exp is the matrix exponential of the twist", "[algo][sfm]") {
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 0.7);
  for (int i = 0; i < 50; ++i) {
    Vec6<double> xi;
    for (int k = 0; k < 6; ++k) xi(k) = n(rng);
    if (i % 5 == 0) xi.tail<3>() *= 1e-7;  // the small-angle branch
    // exp of the 4x4 twist by its Taylor series (converges fast for |xi| ~ 1): an independent reference.
    Eigen::Matrix4d X = Eigen::Matrix4d::Zero();
    X.topLeftCorner<3, 3>() = fovea::sfm::hat<double>(xi.tail<3>());
    X.topRightCorner<3, 1>() = xi.head<3>();
    Eigen::Matrix4d term = Eigen::Matrix4d::Identity();
    Eigen::Matrix4d sum = Eigen::Matrix4d::Identity();
    for (int k = 1; k < 40; ++k) {
      term = (term * X / k).eval();
      sum += term;
    }
    REQUIRE((fovea::sfm::se3Exp<double>(xi).matrix() - sum).norm() < 1e-11);
  }
}

TEST_CASE("applyLeftIncrement keeps float rotations orthonormal over many steps", "[algo][sfm]") {
  fovea::geo::Pose3f T;
  Vec6<float> xi;
  xi << 0.01f, -0.02f, 0.005f, 0.03f, -0.01f, 0.02f;
  for (int i = 0; i < 2000; ++i) fovea::sfm::applyLeftIncrement<float>(T, xi);
  REQUIRE((T.R.transpose() * T.R - Eigen::Matrix3f::Identity()).norm() < 1e-5f);
  REQUIRE(T.R.determinant() == Approx(1.0f).margin(1e-5));
}

TEST_CASE("float exponentials agree with double across the series switch", "[algo][sfm]") {
  for (double angle : {1e-7, 1e-4, 0.01, 0.0316, 0.032, 0.1, 1.0, 3.0}) {
    const Vec3<double> w = Vec3<double>(0.3, -0.5, 0.8).normalized() * angle;
    Vec6<double> xi;
    xi << 0.4, -0.2, 0.9, w;
    const Eigen::Matrix4d ref = fovea::sfm::se3Exp<double>(xi).matrix();
    const Eigen::Matrix4f got = fovea::sfm::se3Exp<float>(xi.cast<float>()).matrix();
    INFO("angle " << angle);
    REQUIRE((got.cast<double>() - ref).norm() < 1e-6);
  }
}
