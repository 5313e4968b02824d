// Pose3: a rigid transform (rotation matrix + translation) in fixed-size Eigen, named T_a_b by the frames it joins.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>

namespace fovea::geo {

template <class S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <class S>
using Mat3 = Eigen::Matrix<S, 3, 3>;

/// A rigid transform T_a_b: maps a point expressed in frame b to frame a, p_a = R * p_b + t. So
/// T_a_c = T_a_b * T_b_c, and T_b_a = T_a_b.inverse(). The rotation is kept as an orthonormal matrix:
/// composing and applying it are the hot operations, and a matrix needs no normalisation between them.
template <class S>
struct Pose3 {
  Mat3<S> R = Mat3<S>::Identity();
  Vec3<S> t = Vec3<S>::Zero();

  Pose3() = default;
  Pose3(const Mat3<S>& rotation, const Vec3<S>& translation) : R(rotation), t(translation) {}

  static Pose3 identity() { return Pose3(); }

  /// From a unit quaternion in W, X, Y, Z order (WPILib's and Eigen's constructor order) and a translation.
  /// The quaternion is normalised here; a zero quaternion is the caller's bug.
  static Pose3 fromQuaternion(S w, S x, S y, S z, const Vec3<S>& translation) {
    return Pose3(Eigen::Quaternion<S>(w, x, y, z).normalized().toRotationMatrix(), translation);
  }

  /// From an axis-angle (Rodrigues) vector in radians, as cv::solvePnP returns it, and a translation.
  static Pose3 fromRotationVector(const Vec3<S>& rvec, const Vec3<S>& translation) {
    const S angle = rvec.norm();
    if (angle < S(1e-12)) return Pose3(Mat3<S>::Identity(), translation);
    return Pose3(Eigen::AngleAxis<S>(angle, rvec / angle).toRotationMatrix(), translation);
  }

  Pose3 operator*(const Pose3& other) const { return Pose3(R * other.R, R * other.t + t); }
  Vec3<S> operator*(const Vec3<S>& point) const { return R * point + t; }

  [[nodiscard]] Pose3 inverse() const {
    const Mat3<S> Rt = R.transpose();
    return Pose3(Rt, -(Rt * t));
  }

  /// The rotation as a unit quaternion W, X, Y, Z with W >= 0 (one of the two equal quaternions, chosen so
  /// outputs are stable).
  [[nodiscard]] std::array<S, 4> quaternionWxyz() const {
    Eigen::Quaternion<S> q(R);
    q.normalize();
    if (q.w() < S(0)) q.coeffs() = -q.coeffs();
    return {q.w(), q.x(), q.y(), q.z()};
  }

  /// The rotation as an axis-angle vector in radians (cv::Rodrigues form).
  [[nodiscard]] Vec3<S> rotationVector() const {
    const Eigen::AngleAxis<S> aa(R);
    return aa.axis() * aa.angle();
  }

  template <class U>
  [[nodiscard]] Pose3<U> cast() const {
    return Pose3<U>(R.template cast<U>(), t.template cast<U>());
  }

  /// 4x4 homogeneous matrix.
  [[nodiscard]] Eigen::Matrix<S, 4, 4> matrix() const {
    Eigen::Matrix<S, 4, 4> m = Eigen::Matrix<S, 4, 4>::Identity();
    m.template topLeftCorner<3, 3>() = R;
    m.template topRightCorner<3, 1>() = t;
    return m;
  }
};

using Pose3d = Pose3<double>;
using Pose3f = Pose3<float>;

/// Angle of a rotation matrix in radians, in [0, pi]: the geodesic distance from the identity.
template <class S>
S rotationAngleRad(const Mat3<S>& R) {
  const S c = std::clamp((R.trace() - S(1)) / S(2), S(-1), S(1));
  return std::acos(c);
}

/// Rotation angle between two poses' rotations in radians.
template <class S>
S rotationDistanceRad(const Pose3<S>& a, const Pose3<S>& b) {
  return rotationAngleRad<S>(a.R.transpose() * b.R);
}

}  // namespace fovea::geo
