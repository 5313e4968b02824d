// Multi-view triangulation of one point by the linear (DLT) method, with the gates that decide whether the
// point may enter the map: positive depth, enough parallax, small reprojection error.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/geometry/symmetric_eigen.hpp"
#include "fovea/algo/sfm/reprojection.hpp"

namespace fovea::sfm {

/// One view of the point: the camera's pose, its pinhole and the undistorted pixel.
template <class S>
struct TriangulationView {
  geo::Pose3<S> T_camera_world;
  Pinhole<S> K;
  Vec2<S> px;
};

/// Acceptance gates. The angle is the largest angle between two viewing rays at the point: below ~1-2 degrees
/// depth is poorly determined (COLMAP's default min_tri_angle is 1.5 deg; ORB-SLAM uses a cosine of 0.9998).
template <class S>
struct TriangulationGates {
  S min_angle_rad = S(1.5 * 3.14159265358979323846 / 180.0);
  S max_reprojection_px = S(2);  ///< in every view

  bool operator==(const TriangulationGates&) const = default;
};

enum class TriangulationStatus : std::uint8_t {
  kOk,
  kTooFewViews,       ///< fewer than two views
  kDegenerate,        ///< the solution is at infinity (parallel rays) or not finite
  kBehindCamera,      ///< not in front of every camera
  kSmallAngle,        ///< below min_angle_rad
  kLargeReprojection, ///< above max_reprojection_px in some view
};

constexpr const char* triangulationStatusName(TriangulationStatus s) {
  switch (s) {
    case TriangulationStatus::kOk: return "ok";
    case TriangulationStatus::kTooFewViews: return "too-few-views";
    case TriangulationStatus::kDegenerate: return "degenerate";
    case TriangulationStatus::kBehindCamera: return "behind-camera";
    case TriangulationStatus::kSmallAngle: return "small-angle";
    case TriangulationStatus::kLargeReprojection: return "large-reprojection";
  }
  return "unknown";
}

template <class S>
struct TriangulatedPoint {
  Vec3<S> p_world = Vec3<S>::Zero();
  TriangulationStatus status = TriangulationStatus::kTooFewViews;
  S max_angle_rad = S(0);
  S max_reprojection_px = S(0);

  [[nodiscard]] bool ok() const { return status == TriangulationStatus::kOk; }
};

/// Triangulates from two or more views by the homogeneous DLT (Hartley & Zisserman, "Multiple View Geometry",
/// 2nd ed., sec. 12.2) in normalised coordinates: each view adds the rows x P3 - P1 and y P3 - P2 (each scaled
/// to unit length, which balances near and far views), and the point is the eigenvector of A^T A (4x4, fixed
/// size: no allocation) with the smallest eigenvalue. Then the gates, in order: depth, angle, reprojection.
/// The point is returned even when a gate fails, so callers can count why.
template <class S>
TriangulatedPoint<S> triangulateDlt(std::span<const TriangulationView<S>> views, const TriangulationGates<S>& gates) {
  TriangulatedPoint<S> out;
  if (views.size() < 2) return out;
  Eigen::Matrix<S, 4, 4> AtA = Eigen::Matrix<S, 4, 4>::Zero();
  for (const TriangulationView<S>& v : views) {
    const geo::Vec3<S> xn = v.K.normalised(v.px);
    const S x = xn.x(), y = xn.y();
    Eigen::Matrix<S, 3, 4> P;
    P.template leftCols<3>() = v.T_camera_world.R;
    P.col(3) = v.T_camera_world.t;
    Eigen::Matrix<S, 1, 4> r0 = x * P.row(2) - P.row(0);
    Eigen::Matrix<S, 1, 4> r1 = y * P.row(2) - P.row(1);
    r0 /= std::max(r0.norm(), std::numeric_limits<S>::min());
    r1 /= std::max(r1.norm(), std::numeric_limits<S>::min());
    AtA.noalias() += r0.transpose() * r0 + r1.transpose() * r1;
  }
  const Eigen::Matrix<S, 4, 1> X = geo::smallestEigenvectorSymmetric<S, 4>(AtA);
  using std::abs;
  if (!(abs(X(3)) > S(1e-12) * X.template head<3>().norm()) || !X.allFinite()) {
    out.status = TriangulationStatus::kDegenerate;
    return out;
  }
  out.p_world = X.template head<3>() / X(3);
  S max_err = S(0);
  S min_cos = S(1);
  bool behind = false;
  for (std::size_t i = 0; i < views.size(); ++i) {
    bool valid = false;
    const Vec2<S> r = reprojectionResidual<S>(views[i].K, views[i].T_camera_world, out.p_world, views[i].px, nullptr,
                                              nullptr, &valid);
    if (!valid) behind = true;
    max_err = std::max(max_err, r.norm());
    const Vec3<S> ci = -(views[i].T_camera_world.R.transpose() * views[i].T_camera_world.t);
    const Vec3<S> ri = (out.p_world - ci).normalized();
    for (std::size_t j = 0; j < i; ++j) {
      const Vec3<S> cj = -(views[j].T_camera_world.R.transpose() * views[j].T_camera_world.t);
      min_cos = std::min(min_cos, ri.dot((out.p_world - cj).normalized()));
    }
  }
  out.max_reprojection_px = max_err;
  out.max_angle_rad = std::acos(std::clamp(min_cos, S(-1), S(1)));
  if (behind) {
    out.status = TriangulationStatus::kBehindCamera;
  } else if (out.max_angle_rad < gates.min_angle_rad) {
    out.status = TriangulationStatus::kSmallAngle;
  } else if (!(max_err <= gates.max_reprojection_px)) {
    out.status = TriangulationStatus::kLargeReprojection;
  } else {
    out.status = TriangulationStatus::kOk;
  }
  return out;
}

}  // namespace fovea::sfm
