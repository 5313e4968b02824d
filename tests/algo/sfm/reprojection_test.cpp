// Tests for fovea/algo/sfm/reprojection.hpp and robust_loss.hpp: analytic Jacobians against central finite
// differences through the SE(3) left update, behind-camera handling, and the robust losses' derivatives.
#include "fovea/algo/sfm/reprojection.hpp"

#include <catch2/catch.hpp>
#include <random>

#include "fovea/algo/sfm/robust_loss.hpp"

using fovea::geo::Pose3d;
using fovea::sfm::Pinhole;
using fovea::sfm::Vec2;
using fovea::sfm::Vec3;
using fovea::sfm::Vec6;

TEST_CASE("reprojection Jacobians match central finite differences", "[algo][sfm]") {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  const Pinhole<double> K{520.0, 515.0, 318.0, 242.0};
  for (int trial = 0; trial < 100; ++trial) {
    double r[3], t[3], p[3];
    for (double& v : r) v = n(rng);
    for (double& v : t) v = 0.3 * n(rng);
    for (double& v : p) v = 0.5 * n(rng);
    const Pose3d T = Pose3d::fromRotationVector(Vec3<double>(r[0], r[1], r[2]), Vec3<double>(t[0], t[1], t[2]));
    // A point 2-6 m in front of the camera, moved a little so it is not on the axis.
    const double depth = 2.0 + 4.0 * std::abs(std::tanh(n(rng)));
    const Vec3<double> p_c(p[0], p[1], depth);
    const Vec3<double> p_w = T.inverse() * p_c;
    const Vec2<double> obs(300.0, 250.0);
    Eigen::Matrix<double, 2, 6> Jc;
    Eigen::Matrix<double, 2, 3> Jp;
    bool valid = false;
    fovea::sfm::reprojectionResidual<double>(K, T, p_w, obs, &Jc, &Jp, &valid);
    REQUIRE(valid);
    const double h = 1e-6;
    Eigen::Matrix<double, 2, 6> Jc_fd;
    for (int k = 0; k < 6; ++k) {
      Vec6<double> d = Vec6<double>::Zero();
      d(k) = h;
      Pose3d Tp = T, Tm = T;
      fovea::sfm::applyLeftIncrement<double>(Tp, d);
      fovea::sfm::applyLeftIncrement<double>(Tm, Vec6<double>(-d));
      Jc_fd.col(k) = (fovea::sfm::reprojectionResidual<double>(K, Tp, p_w, obs) -
                      fovea::sfm::reprojectionResidual<double>(K, Tm, p_w, obs)) / (2 * h);
    }
    Eigen::Matrix<double, 2, 3> Jp_fd;
    for (int k = 0; k < 3; ++k) {
      Vec3<double> d = Vec3<double>::Zero();
      d(k) = h;
      Jp_fd.col(k) = (fovea::sfm::reprojectionResidual<double>(K, T, Vec3<double>(p_w + d), obs) -
                      fovea::sfm::reprojectionResidual<double>(K, T, Vec3<double>(p_w - d), obs)) / (2 * h);
    }
    // Central differences with h = 1e-6 are good to ~1e-7 relative on entries of ~100-1000 px per unit.
    INFO("trial " << trial << "\nJc\n" << Jc << "\nfd\n" << Jc_fd);
    REQUIRE((Jc - Jc_fd).norm() < 1e-6 * (1.0 + Jc.norm()));
    REQUIRE((Jp - Jp_fd).norm() < 1e-6 * (1.0 + Jp.norm()));
  }
}

TEST_CASE("a point behind the camera gives an invalid residual", "[algo][sfm]") {
  const Pinhole<double> K{500.0, 500.0, 320.0, 240.0};
  bool valid = true;
  const Vec2<double> r =
      fovea::sfm::reprojectionResidual<double>(K, Pose3d(), Vec3<double>(0.1, 0.2, -1.0), Vec2<double>(0, 0),
                                               nullptr, nullptr, &valid);
  REQUIRE_FALSE(valid);
  REQUIRE(r.isZero());
  fovea::sfm::reprojectionResidual<double>(K, Pose3d(), Vec3<double>(0.1, 0.2, 0.0), Vec2<double>(0, 0), nullptr,
                                           nullptr, &valid);
  REQUIRE_FALSE(valid);
}

TEST_CASE("robust losses match their definitions and derivatives", "[algo][sfm]") {
  using fovea::sfm::LossKind;
  using fovea::sfm::RobustLoss;
  for (LossKind kind : {LossKind::kTrivial, LossKind::kHuber, LossKind::kCauchy}) {
    const RobustLoss<double> loss{kind, 2.0};
    for (double s : {0.0, 0.5, 3.9, 4.0, 4.1, 10.0, 1000.0}) {
      const auto v = loss.evaluate(s);
      if (s > 0.1) {
        const double h = 1e-6 * s;
        const double d = (loss.evaluate(s + h).rho - loss.evaluate(s - h).rho) / (2 * h);
        REQUIRE(v.rho1 == Approx(d).epsilon(1e-6));
      }
      // Every loss is s near zero (rho(0) = 0, rho'(0) = 1) and no loss exceeds least squares.
      REQUIRE(v.rho <= s + 1e-12);
      if (s == 0.0) {
        REQUIRE(v.rho == 0.0);
        REQUIRE(v.rho1 == 1.0);
      }
    }
  }
  // The closed forms: Huber 2 a sqrt(s) - a^2 beyond a^2, Cauchy a^2 log(1 + s / a^2).
  REQUIRE(RobustLoss<double>{LossKind::kHuber, 2.0}.evaluate(16.0).rho == Approx(2 * 2 * 4 - 4));
  REQUIRE(RobustLoss<double>{LossKind::kCauchy, 2.0}.evaluate(16.0).rho == Approx(4 * std::log(5.0)));
}
