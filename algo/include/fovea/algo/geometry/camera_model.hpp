// The pinhole camera with OpenCV's distortion models: intrinsics as plain data, projection and undistortion.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::geo {

template <class S>
using Vec2 = Eigen::Matrix<S, 2, 1>;

/// OpenCV's distortion models, named by their coefficient count. Coefficients are in OpenCV's order:
/// k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y.
enum class DistortionModel : std::uint8_t {
  kNone = 0,         ///< no distortion
  kRadTan5 = 5,      ///< k1 k2 p1 p2 k3 (OpenCV's default, "plumb bob")
  kRational8 = 8,    ///< + k4 k5 k6 (CALIB_RATIONAL_MODEL; PhotonVision's default)
  kThinPrism12 = 12, ///< + s1 s2 s3 s4 (CALIB_THIN_PRISM_MODEL)
  kTilted14 = 14,    ///< + tau_x tau_y (CALIB_TILTED_MODEL)
};

/// Number of coefficients a model uses.
constexpr int coefficientCount(DistortionModel model) { return static_cast<int>(model); }

/// A calibrated camera at one resolution: size in pixels, focal lengths and principal point in pixels
/// (OpenCV's convention: pixel centres at integer coordinates), and distortion coefficients.
struct CameraIntrinsics {
  int width_px = 0;
  int height_px = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  DistortionModel model = DistortionModel::kNone;
  std::array<double, 14> dist{};  ///< OpenCV order; entries past the model's count are zero

  friend bool operator==(const CameraIntrinsics&, const CameraIntrinsics&) = default;
};

/// An ideal pinhole camera from a horizontal field of view (the quick estimate for an uncalibrated camera):
/// f = (width / 2) / tan(hfov / 2), square pixels, principal point at the image centre.
inline CameraIntrinsics intrinsicsFromHfov(int width_px, int height_px, double hfov_rad) {
  CameraIntrinsics k;
  k.width_px = width_px;
  k.height_px = height_px;
  k.fx = k.fy = 0.5 * width_px / std::tan(0.5 * hfov_rad);
  k.cx = 0.5 * (width_px - 1);
  k.cy = 0.5 * (height_px - 1);
  return k;
}

/// Applies the distortion model to a normalised image point (x/z, y/z). This is OpenCV's projectPoints
/// formula (radial rational polynomial, tangential, thin prism; the tilt of kTilted14 is applied too).
template <class S>
Vec2<S> distortNormalized(const CameraIntrinsics& k, const Vec2<S>& xy) {
  if (k.model == DistortionModel::kNone) return xy;
  const auto& d = k.dist;
  const S x = xy.x(), y = xy.y();
  const S r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const S num = S(1) + S(d[0]) * r2 + S(d[1]) * r4 + S(d[4]) * r6;
  const S den = S(1) + S(d[5]) * r2 + S(d[6]) * r4 + S(d[7]) * r6;
  const S radial = num / den;
  S xd = x * radial + S(2 * d[2]) * x * y + S(d[3]) * (r2 + S(2) * x * x) + S(d[8]) * r2 + S(d[9]) * r4;
  S yd = y * radial + S(d[2]) * (r2 + S(2) * y * y) + S(2 * d[3]) * x * y + S(d[10]) * r2 + S(d[11]) * r4;
  if (k.model == DistortionModel::kTilted14 && (d[12] != 0 || d[13] != 0)) {
    // OpenCV's computeTiltProjectionMatrix: a rotation of the sensor plane, then projection back onto it.
    const S cx = std::cos(S(d[13])), sx = std::sin(S(d[13]));  // tau_y rotates about x
    const S cy = std::cos(S(d[12])), sy = std::sin(S(d[12]));  // tau_x rotates about y
    Mat3<S> Rx, Ry;
    Rx << S(1), S(0), S(0), S(0), cx, sx, S(0), -sx, cx;
    Ry << cy, S(0), -sy, S(0), S(1), S(0), sy, S(0), cy;
    const Mat3<S> R = Ry * Rx;
    Mat3<S> proj;
    proj << R(2, 2), S(0), -R(0, 2), S(0), R(2, 2), -R(1, 2), S(0), S(0), S(1);
    const Vec3<S> v = proj * R * Vec3<S>(xd, yd, S(1));
    xd = v.x() / v.z();
    yd = v.y() / v.z();
  }
  return Vec2<S>(xd, yd);
}

/// Projects a point in the OpenCV camera frame (metres, z forward) to pixels. The caller checks z > 0.
template <class S>
Vec2<S> project(const CameraIntrinsics& k, const Vec3<S>& p_camera) {
  const Vec2<S> d = distortNormalized<S>(k, Vec2<S>(p_camera.x() / p_camera.z(), p_camera.y() / p_camera.z()));
  return Vec2<S>(S(k.fx) * d.x() + S(k.cx), S(k.fy) * d.y() + S(k.cy));
}

/// Iteration count of undistortNormalized: fixed, so its cost is bounded (OpenCV's undistortPoints uses 5
/// by default, too few near the corners of wide lenses; 20 converges to < 1e-6 px on the models we meet).
inline constexpr int kUndistortIterations = 20;

/// Inverts the distortion: the normalised point (x/z, y/z) whose projection is `pixel`. Fixed-point iteration
/// as in OpenCV's undistortPoints (x = (xd - tangential) / radial), kUndistortIterations steps; kNotConverged
/// when the final residual is above `tolerance_px` (the distortion folds there, or the point is far outside
/// the calibrated area).
template <class S>
Expected<Vec2<S>> undistortNormalized(const CameraIntrinsics& k, const Vec2<S>& pixel, S tolerance_px = S(1e-3)) {
  const Vec2<S> xd((pixel.x() - S(k.cx)) / S(k.fx), (pixel.y() - S(k.cy)) / S(k.fy));
  if (k.model == DistortionModel::kNone) return xd;
  Vec2<S> xy = xd;
  for (int i = 0; i < kUndistortIterations; ++i) {
    // Newton-free fixed point: correct by the distortion error measured at the current estimate.
    const Vec2<S> err = distortNormalized<S>(k, xy) - xd;
    xy -= err;
  }
  const Vec2<S> back = distortNormalized<S>(k, xy);
  const S residual_px = std::hypot((back.x() - xd.x()) * S(k.fx), (back.y() - xd.y()) * S(k.fy));
  if (!(residual_px <= tolerance_px)) {
    return std::unexpected(makeError(Errc::kNotConverged, "undistortion did not converge", "pixel (%.1f, %.1f)",
                                     static_cast<double>(pixel.x()), static_cast<double>(pixel.y())));
  }
  return xy;
}

/// Unit ray in the OpenCV camera frame through `pixel` (errors as undistortNormalized).
template <class S>
Expected<Vec3<S>> unprojectRay(const CameraIntrinsics& k, const Vec2<S>& pixel) {
  auto xy = undistortNormalized<S>(k, pixel);
  if (!xy) return std::unexpected(xy.error());
  return Vec3<S>(xy->x(), xy->y(), S(1)).normalized();
}

}  // namespace fovea::geo
