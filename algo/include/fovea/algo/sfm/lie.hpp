// SO(3) and SE(3) exponential and logarithm maps: the local (tangent-space) pose updates of bundle adjustment.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::sfm {

template <class S>
using Vec3 = geo::Vec3<S>;
template <class S>
using Mat3 = geo::Mat3<S>;
template <class S>
using Vec6 = Eigen::Matrix<S, 6, 1>;

/// The skew-symmetric matrix [v]x with [v]x * w = v.cross(w).
template <class S>
Mat3<S> hat(const Vec3<S>& v) {
  Mat3<S> m;
  m << S(0), -v.z(), v.y(), v.z(), S(0), -v.x(), -v.y(), v.x(), S(0);
  return m;
}

/// Coefficients of the SO(3)/SE(3) exponentials at angle theta (theta2 = theta^2): a = sin(t)/t,
/// b = (1 - cos t)/t^2, c = (t - sin t)/t^3. Near zero the closed forms cancel, so their Taylor series to
/// fourth order are used below a threshold where the dropped terms are under the precision (t^4/120 < 1e-18
/// in double at t < 1e-4; t^4/5040 < 1e-10 in float at t < 0.03).
template <class S>
struct ExpCoefficients {
  S a, b, c;
  explicit ExpCoefficients(S theta2) {
    constexpr S kSeriesBelow = sizeof(S) < 8 ? S(1e-3) : S(1e-8);
    if (theta2 < kSeriesBelow) {
      a = S(1) - theta2 / S(6) + theta2 * theta2 / S(120);
      b = S(0.5) - theta2 / S(24) + theta2 * theta2 / S(720);
      c = S(1) / S(6) - theta2 / S(120) + theta2 * theta2 / S(5040);
    } else {
      const S theta = std::sqrt(theta2);
      const S s = std::sin(theta);
      const S half = std::sin(theta / S(2));
      a = s / theta;
      b = S(2) * half * half / theta2;  // 1 - cos t = 2 sin^2(t/2), without the cancellation
      c = (theta - s) / (theta2 * theta);
    }
  }
};

/// Rodrigues' formula: the rotation by |omega| radians about omega / |omega|, R = I + a W + b W^2
/// (Barfoot, "State Estimation for Robotics", eq. 7.19).
template <class S>
Mat3<S> so3Exp(const Vec3<S>& omega) {
  const ExpCoefficients<S> k(omega.squaredNorm());
  const Mat3<S> W = hat<S>(omega);
  return Mat3<S>::Identity() + k.a * W + k.b * W * W;
}

/// The rotation vector (radians) of a rotation matrix, inverse of so3Exp on angles below pi.
template <class S>
Vec3<S> so3Log(const Mat3<S>& R) {
  const Eigen::AngleAxis<S> aa(R);
  return aa.axis() * aa.angle();
}

/// SE(3) exponential of xi = (rho, omega): translation part first, as Sophus orders the tangent. Returns
/// (Exp(omega), V * rho) with V = I + b W + c W^2 (Barfoot eq. 7.85).
template <class S>
geo::Pose3<S> se3Exp(const Vec6<S>& xi) {
  const Vec3<S> rho = xi.template head<3>();
  const Vec3<S> omega = xi.template tail<3>();
  const ExpCoefficients<S> k(omega.squaredNorm());
  const Mat3<S> W = hat<S>(omega);
  const Mat3<S> W2 = W * W;
  const Mat3<S> R = Mat3<S>::Identity() + k.a * W + k.b * W2;
  const Mat3<S> V = Mat3<S>::Identity() + k.b * W + k.c * W2;
  return geo::Pose3<S>(R, V * rho);
}

/// The left update of bundle adjustment: T <- Exp(xi) * T, then the rotation re-orthonormalised (through a
/// unit quaternion) so that float poses do not drift off SO(3) over many iterations.
template <class S>
void applyLeftIncrement(geo::Pose3<S>& T, const Vec6<S>& xi) {
  T = se3Exp<S>(xi) * T;
  Eigen::Quaternion<S> q(T.R);
  q.normalize();
  T.R = q.toRotationMatrix();
}

}  // namespace fovea::sfm
