// Pose of one square tag from its four corners: IPPE (Collins & Bartoli 2014), both solutions and their errors.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::tags {

using geo::Mat3;
using geo::Pose3d;
using geo::Vec2;
using geo::Vec3;

// Tag frames.
//  tag      WPILib's tag frame (the field layout's): +X out of the face toward the viewer, +Z up, +Y to the right
//           of a viewer facing the tag. Every T_camera_tag fovea outputs uses this frame.
//  square   the planar frame IPPE works in (OpenCV's SOLVEPNP_IPPE_SQUARE model): x right and y up as seen by
//           the viewer, z = x cross y out of the face, corners at (+-s/2, +-s/2, 0).

/// Rotation R_square_tag: p_square = (p_tag.y, p_tag.z, p_tag.x).
inline Mat3<double> R_square_tag() {
  Mat3<double> R;
  R << 0, 1, 0,  //
      0, 0, 1,   //
      1, 0, 0;
  return R;
}

/// Corner `index` of a tag of edge `size_m` in the square frame, in libapriltag's corner order
/// (bottom-left, bottom-right, top-right, top-left of an upright tag).
inline Vec3<double> squareCorner(int index, double size_m) {
  const double h = 0.5 * size_m;
  switch (index) {
    case 0: return {-h, -h, 0};
    case 1: return {h, -h, 0};
    case 2: return {h, h, 0};
    default: return {-h, h, 0};
  }
}

/// Corner `index` (libapriltag's order) in WPILib's tag frame: the face is the tag's Y-Z plane.
inline Vec3<double> tagCorner(int index, double size_m) { return R_square_tag().transpose() * squareCorner(index, size_m); }

/// The two IPPE poses of one tag, best first. Errors are RMS reprojection errors over the four corners, pixels,
/// with the camera's distortion.
struct SquarePose {
  Pose3d T_camera_square[2];  ///< square frame -> OpenCV camera frame
  double error_px[2] = {0, 0};

  /// best error / alternative error: near 1 when the two flips are indistinguishable; > 0.2 counts as ambiguous
  /// (PhotonVision and WPILib use that figure).
  [[nodiscard]] double ambiguity() const { return error_px[1] > 0 ? error_px[0] / error_px[1] : 1.0; }
  /// Pose of WPILib's tag frame for solution `i`.
  [[nodiscard]] Pose3d T_camera_tag(int i) const {
    return T_camera_square[i] * Pose3d(R_square_tag(), Vec3<double>::Zero());
  }
};

/// Homography taking the canonical square's corners (+-1, libapriltag order) to four image points (any plane
/// coordinates), with H(2,2) = 1. Closed form of the unit-square-to-quad projective map (Heckbert, "Fundamentals
/// of Texture Mapping and Image Warping", 1989, sec. 2.2.3), composed with the map from +-1 to the unit square.
/// kDegenerate when three corners are collinear.
inline Expected<Mat3<double>> squareHomography(const std::array<Vec2<double>, 4>& image) {
  // Unit square (0,0), (1,0), (1,1), (0,1) -> corners 0, 1, 2, 3 (canonical (-1,-1), (1,-1), (1,1), (-1,1)).
  const double x0 = image[0].x(), y0 = image[0].y(), x1 = image[1].x(), y1 = image[1].y();
  const double x2 = image[2].x(), y2 = image[2].y(), x3 = image[3].x(), y3 = image[3].y();
  const double sx = x0 - x1 + x2 - x3, sy = y0 - y1 + y2 - y3;
  const double dx1 = x1 - x2, dx2 = x3 - x2, dy1 = y1 - y2, dy2 = y3 - y2;
  const double den = dx1 * dy2 - dx2 * dy1;
  const double scale = std::abs(dx1) + std::abs(dx2) + std::abs(dy1) + std::abs(dy2);
  if (!(std::abs(den) > 1e-12 * scale * scale)) return fail(Errc::kDegenerate, "tag corners are collinear");
  const double g = (sx * dy2 - dx2 * sy) / den;
  const double h = (dx1 * sy - sx * dy1) / den;
  Mat3<double> M;
  M << x1 - x0 + g * x1, x3 - x0 + h * x3, x0,  //
      y1 - y0 + g * y1, y3 - y0 + h * y3, y0,   //
      g, h, 1.0;
  Mat3<double> S;  // (X, Y) in [-1, 1] -> (u, v) in [0, 1]
  S << 0.5, 0, 0.5, 0, 0.5, 0.5, 0, 0, 1;
  Mat3<double> H = M * S;
  if (!(std::abs(H(2, 2)) > 1e-15)) return fail(Errc::kDegenerate, "tag homography is singular");
  H /= H(2, 2);
  if (!H.allFinite()) return fail(Errc::kDegenerate, "tag homography is not finite");
  return H;
}

namespace detail {

/// Least-squares translation for a known rotation: u_i (r3.X_i + tz) = r1.X_i + tx (and v), over the corners
/// (IPPE's translation step). `normalized` are undistorted image points (x/z, y/z).
inline Vec3<double> translationForRotation(const Mat3<double>& R, const std::array<Vec2<double>, 4>& normalized,
                                           double size_m) {
  Mat3<double> AtA = Mat3<double>::Zero();
  Vec3<double> Atb = Vec3<double>::Zero();
  for (int i = 0; i < 4; ++i) {
    const Vec3<double> q = R * squareCorner(i, size_m);
    const double u = normalized[static_cast<std::size_t>(i)].x(), v = normalized[static_cast<std::size_t>(i)].y();
    const Vec3<double> a1(1, 0, -u), a2(0, 1, -v);
    AtA += a1 * a1.transpose() + a2 * a2.transpose();
    Atb += a1 * (u * q.z() - q.x()) + a2 * (v * q.z() - q.y());
  }
  return AtA.inverse() * Atb;  // 3x3 cofactor inverse; AtA is well conditioned (identity-like)
}

}  // namespace detail

/// RMS reprojection error in pixels of `T_camera_square` over the four corners; infinity when a corner is
/// behind the camera.
inline double squareReprojectionErrorPx(const geo::CameraIntrinsics& k, const Pose3d& T_camera_square,
                                        const std::array<Vec2<double>, 4>& corners_px, double size_m) {
  double sum = 0;
  for (int i = 0; i < 4; ++i) {
    const Vec3<double> p = T_camera_square * squareCorner(i, size_m);
    if (!(p.z() > 1e-9)) return INFINITY;
    sum += (geo::project<double>(k, p) - corners_px[static_cast<std::size_t>(i)]).squaredNorm();
  }
  return std::sqrt(sum / 4.0);
}

/// IPPE for a square of edge `size_m` seen at `corners_px` (OpenCV pixel convention, libapriltag's order):
/// undistorts the corners, fits the homography from the canonical square, and solves the pose analytically at
/// the square's centre (Collins & Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 2014, sec. 4):
/// with J the homography's Jacobian and v the centre's image, R = Rv [R~ ; +-b^T | .] where A = B^-1 J,
/// R~ = A / gamma, gamma = A's largest singular value. The two signs of b are the two solutions; each gets the
/// least-squares translation. Errors: kDegenerate (collinear corners), kNotConverged (undistortion failed).
/// Allocation-free.
inline Expected<SquarePose> solveIppeSquare(const geo::CameraIntrinsics& k, const std::array<Vec2<double>, 4>& corners_px,
                                            double size_m) {
  std::array<Vec2<double>, 4> normalized;
  for (int i = 0; i < 4; ++i) {
    auto n = geo::undistortNormalized<double>(k, corners_px[static_cast<std::size_t>(i)]);
    if (!n) return std::unexpected(n.error());
    normalized[static_cast<std::size_t>(i)] = *n;
  }
  auto Hx = squareHomography(normalized);
  if (!Hx) return std::unexpected(Hx.error());
  const Mat3<double>& H = *Hx;
  // Jacobian of the homography at the square's centre (0, 0), and the centre's image v.
  Eigen::Matrix2d J;
  J << H(0, 0) - H(2, 0) * H(0, 2), H(0, 1) - H(2, 1) * H(0, 2),  //
      H(1, 0) - H(2, 0) * H(1, 2), H(1, 1) - H(2, 1) * H(1, 2);
  const double p = H(0, 2), q = H(1, 2);
  // Rv: the smallest rotation taking +z onto the ray through v.
  const Vec3<double> d = Vec3<double>(p, q, 1.0).normalized();
  Mat3<double> Rv = Mat3<double>::Identity();
  const Vec3<double> axis = Vec3<double>::UnitZ().cross(d);
  const double s = axis.norm();
  if (s > 1e-15) {
    Rv = Eigen::AngleAxisd(std::atan2(s, d.z()), axis / s).toRotationMatrix();
  }
  // B = [I2 | -v] Rv(:, 0:2); A = B^-1 J (the rotation's first two columns, scaled, in the ray's frame).
  Eigen::Matrix2d B;
  B << Rv(0, 0) - p * Rv(2, 0), Rv(0, 1) - p * Rv(2, 1),  //
      Rv(1, 0) - q * Rv(2, 0), Rv(1, 1) - q * Rv(2, 1);
  if (std::abs(B.determinant()) < 1e-15) return fail(Errc::kDegenerate, "tag centre projection is degenerate");
  const Eigen::Matrix2d A = B.inverse() * J;
  // Largest singular value of A, closed form for 2x2.
  const double a00 = A(0, 0), a01 = A(0, 1), a10 = A(1, 0), a11 = A(1, 1);
  const double ata00 = a00 * a00 + a10 * a10, ata01 = a00 * a01 + a10 * a11, ata11 = a01 * a01 + a11 * a11;
  const double gamma =
      std::sqrt(0.5 * (ata00 + ata11 + std::sqrt((ata00 - ata11) * (ata00 - ata11) + 4.0 * ata01 * ata01)));
  if (!(gamma > 1e-15) || !std::isfinite(gamma)) return fail(Errc::kDegenerate, "tag homography has no scale");
  const Eigen::Matrix2d Rt = A / gamma;
  const double b0 = std::sqrt(std::max(0.0, 1.0 - Rt(0, 0) * Rt(0, 0) - Rt(1, 0) * Rt(1, 0)));
  const double dot = Rt(0, 0) * Rt(0, 1) + Rt(1, 0) * Rt(1, 1);
  const double b1 = (dot >= 0 ? -1.0 : 1.0) * std::sqrt(std::max(0.0, 1.0 - Rt(0, 1) * Rt(0, 1) - Rt(1, 1) * Rt(1, 1)));

  SquarePose out;
  for (int sol = 0; sol < 2; ++sol) {
    const double sign = sol == 0 ? 1.0 : -1.0;
    const Vec3<double> c0(Rt(0, 0), Rt(1, 0), sign * b0);
    const Vec3<double> c1(Rt(0, 1), Rt(1, 1), sign * b1);
    Mat3<double> Rtilde;
    Rtilde.col(0) = c0;
    Rtilde.col(1) = c1;
    Rtilde.col(2) = c0.cross(c1);
    // Re-orthonormalise (the closed form is orthonormal only up to rounding): polar decomposition via SVD-free
    // Gram-Schmidt on the first two columns.
    Vec3<double> x = Rtilde.col(0).normalized();
    Vec3<double> y = (Rtilde.col(1) - x.dot(Rtilde.col(1)) * x).normalized();
    Rtilde.col(0) = x;
    Rtilde.col(1) = y;
    Rtilde.col(2) = x.cross(y);
    const Mat3<double> R = Rv * Rtilde;
    const Vec3<double> t = detail::translationForRotation(R, normalized, size_m);
    out.T_camera_square[sol] = Pose3d(R, t);
    out.error_px[sol] = squareReprojectionErrorPx(k, out.T_camera_square[sol], corners_px, size_m);
  }
  if (out.error_px[1] < out.error_px[0]) {
    std::swap(out.T_camera_square[0], out.T_camera_square[1]);
    std::swap(out.error_px[0], out.error_px[1]);
  }
  if (!std::isfinite(out.error_px[0])) return fail(Errc::kDegenerate, "tag pose puts corners behind the camera");
  return out;
}

}  // namespace fovea::tags
