// The reprojection residual of bundle adjustment and its analytic Jacobians on the SE(3) left update.
#pragma once

#include <Eigen/Core>

#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/lie.hpp"

namespace fovea::sfm {

template <class S>
using Vec2 = Eigen::Matrix<S, 2, 1>;

/// An ideal pinhole camera in pixels: observations given to bundle adjustment are undistorted first
/// (geo::undistortPixel), so the optimisation never iterates through a distortion model.
template <class S>
struct Pinhole {
  S fx_px = S(1), fy_px = S(1), cx_px = S(0), cy_px = S(0);

  bool operator==(const Pinhole&) const = default;

  template <class U>
  [[nodiscard]] Pinhole<U> cast() const {
    return {U(fx_px), U(fy_px), U(cx_px), U(cy_px)};
  }

  /// The normalised image coordinates of a pixel, K^-1 (u, v, 1): the ray through it at depth 1.
  [[nodiscard]] geo::Vec3<S> normalised(const Vec2<S>& px) const {
    return {(px.x() - cx_px) / fx_px, (px.y() - cy_px) / fy_px, S(1)};
  }

  /// The pixel of a point in camera coordinates; false (px untouched) for a point not in front of the camera
  /// (depth below 1e-9, kMinProjectionDepth) or a non-finite result.
  [[nodiscard]] bool project(const geo::Vec3<S>& p_camera, Vec2<S>& px) const {
    if (!(p_camera.z() > S(1e-9))) return false;
    const Vec2<S> u(fx_px * p_camera.x() / p_camera.z() + cx_px, fy_px * p_camera.y() / p_camera.z() + cy_px);
    if (!u.allFinite()) return false;
    px = u;
    return true;
  }
};

/// Smallest depth (in the point's units, along the optical axis) at which a point is projected; closer or behind
/// the camera the residual is reported invalid rather than divided by a near-zero depth.
template <class S>
inline constexpr S kMinProjectionDepth = S(1e-9);

/// Reprojection residual r = pi(K, T_camera_world * p_world) - observed_px (pixels). When given, `J_pose`
/// receives dr/dxi (2x6) for the left update T_camera_world <- Exp(xi) * T_camera_world with xi = (rho, omega),
/// and `J_point` dr/dp_world (2x3). From p_c = T p_w: dp_c/drho = I, dp_c/domega = -[p_c]x, dp_c/dp_w = R.
/// `valid` (when given) is false when the point is not in front of the camera (depth <= kMinProjectionDepth);
/// the residual is then zero and the Jacobians are not written.
template <class S>
Vec2<S> reprojectionResidual(const Pinhole<S>& K, const geo::Pose3<S>& T_camera_world, const Vec3<S>& p_world,
                             const Vec2<S>& observed_px, Eigen::Matrix<S, 2, 6>* J_pose = nullptr,
                             Eigen::Matrix<S, 2, 3>* J_point = nullptr, bool* valid = nullptr) {
  const Vec3<S> p_c = T_camera_world.R * p_world + T_camera_world.t;
  if (!(p_c.z() > kMinProjectionDepth<S>)) {
    if (valid != nullptr) *valid = false;
    return Vec2<S>::Zero();
  }
  if (valid != nullptr) *valid = true;
  const S inv_z = S(1) / p_c.z();
  const S x = p_c.x() * inv_z;
  const S y = p_c.y() * inv_z;
  if (J_pose != nullptr || J_point != nullptr) {
    // d(pixel)/d(p_c) = [fx/z 0 -fx x/z^2; 0 fy/z -fy y/z^2] with x, y the normalised coordinates.
    Eigen::Matrix<S, 2, 3> Jp;
    Jp << K.fx_px * inv_z, S(0), -K.fx_px * x * inv_z, S(0), K.fy_px * inv_z, -K.fy_px * y * inv_z;
    if (J_pose != nullptr) {
      J_pose->template leftCols<3>() = Jp;
      J_pose->template rightCols<3>() = -Jp * hat<S>(p_c);
    }
    if (J_point != nullptr) *J_point = Jp * T_camera_world.R;
  }
  return Vec2<S>(K.fx_px * x + K.cx_px - observed_px.x(), K.fy_px * y + K.cy_px - observed_px.y());
}

}  // namespace fovea::sfm
