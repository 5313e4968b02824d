// The pinhole camera with OpenCV's distortion models: intrinsics as plain data, projection (with Jacobians),
// undistortion, scaling to another resolution and validation.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::geo {

template <class S>
using Vec2 = Eigen::Matrix<S, 2, 1>;
template <class S>
using Mat2 = Eigen::Matrix<S, 2, 2>;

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

/// The smallest model that holds `count` coefficients (OpenCV accepts 4, 5, 8, 12 or 14; a shorter list is
/// the longer one with trailing zeros). kInvalidArgument for a negative count or more than 14.
[[nodiscard]] inline Expected<DistortionModel> modelForCoefficientCount(int count) {
  if (count < 0 || count > 14) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "distortion coefficient count must be 0..14",
                                     "got %d", count));
  }
  if (count == 0) return DistortionModel::kNone;
  if (count <= 5) return DistortionModel::kRadTan5;
  if (count <= 8) return DistortionModel::kRational8;
  if (count <= 12) return DistortionModel::kThinPrism12;
  return DistortionModel::kTilted14;
}

/// Name of a model as fovea's calibration JSON spells it ("radtan5", ...).
constexpr const char* modelName(DistortionModel model) {
  switch (model) {
    case DistortionModel::kNone: return "none";
    case DistortionModel::kRadTan5: return "radtan5";
    case DistortionModel::kRational8: return "rational8";
    case DistortionModel::kThinPrism12: return "thinprism12";
    case DistortionModel::kTilted14: return "tilted14";
  }
  return "unknown";
}

/// The model modelName() spells `name` (kBadInput for any other name).
[[nodiscard]] inline Expected<DistortionModel> modelFromName(std::string_view name) {
  for (auto m : {DistortionModel::kNone, DistortionModel::kRadTan5, DistortionModel::kRational8,
                 DistortionModel::kThinPrism12, DistortionModel::kTilted14}) {
    if (name == modelName(m)) return m;
  }
  return fail(Errc::kBadInput, "unknown distortion model");
}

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

/// The same ideal pinhole camera from a lens focal length and the sensor width (both in mm, e.g. from EXIF):
/// f_px = focal_mm / sensor_width_mm * width_px.
inline CameraIntrinsics intrinsicsFromFocalMm(int width_px, int height_px, double focal_mm, double sensor_width_mm) {
  CameraIntrinsics k;
  k.width_px = width_px;
  k.height_px = height_px;
  k.fx = k.fy = focal_mm / sensor_width_mm * width_px;
  k.cx = 0.5 * (width_px - 1);
  k.cy = 0.5 * (height_px - 1);
  return k;
}

namespace detail {

// OpenCV's computeTiltProjectionMatrix (calib3d/src/distortion_model.hpp): rotate the image plane by tau_x
// about x and tau_y about y (R = R_y R_x), then project back along the optical axis (Scheimpflug camera).
template <class S>
Mat3<S> tiltMatrix(S tau_x, S tau_y) {
  using std::cos, std::sin;
  const S cx = cos(tau_x), sx = sin(tau_x);  // tau_x rotates about x
  const S cy = cos(tau_y), sy = sin(tau_y);  // tau_y rotates about y
  Mat3<S> Rx, Ry;
  Rx << S(1), S(0), S(0), S(0), cx, sx, S(0), -sx, cx;
  Ry << cy, S(0), -sy, S(0), S(1), S(0), sy, S(0), cy;
  const Mat3<S> R = Ry * Rx;
  Mat3<S> proj;
  proj << R(2, 2), S(0), -R(0, 2), S(0), R(2, 2), -R(1, 2), S(0), S(0), S(1);
  const Mat3<S> tilt = proj * R;
  return tilt;
}

}  // namespace detail

/// Applies the distortion model to a normalised image point (x/z, y/z) and, when `J` is not null, writes the
/// 2x2 Jacobian d(distorted)/d(normalised). This is OpenCV's projectPoints model (calib3d documentation,
/// "Detailed description"): rational radial factor (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 +
/// k6 r^6), tangential p1 p2, thin prism s1..s4, then the tilt of kTilted14 as a homography.
template <class S>
Vec2<S> distortNormalized(const CameraIntrinsics& k, const Vec2<S>& xy, Mat2<S>* J = nullptr) {
  if (k.model == DistortionModel::kNone) {
    if (J != nullptr) J->setIdentity();
    return xy;
  }
  const auto& d = k.dist;
  const S k1 = S(d[0]), k2 = S(d[1]), p1 = S(d[2]), p2 = S(d[3]), k3 = S(d[4]);
  const S k4 = S(d[5]), k5 = S(d[6]), k6 = S(d[7]);
  const S s1 = S(d[8]), s2 = S(d[9]), s3 = S(d[10]), s4 = S(d[11]);
  const S x = xy.x(), y = xy.y();
  const S r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const S num = S(1) + k1 * r2 + k2 * r4 + k3 * r6;
  const S den = S(1) + k4 * r2 + k5 * r4 + k6 * r6;
  const S radial = num / den;
  const S xd0 = x * radial + S(2) * p1 * x * y + p2 * (r2 + S(2) * x * x) + s1 * r2 + s2 * r4;
  const S yd0 = y * radial + p1 * (r2 + S(2) * y * y) + S(2) * p2 * x * y + s3 * r2 + s4 * r4;
  Mat2<S> J0;
  if (J != nullptr) {
    // d radial / d r2 by the quotient rule; d r2 / dx = 2x.
    const S dnum = k1 + S(2) * k2 * r2 + S(3) * k3 * r4;
    const S dden = k4 + S(2) * k5 * r2 + S(3) * k6 * r4;
    const S drad = (dnum * den - num * dden) / (den * den);
    J0(0, 0) = radial + S(2) * x * x * drad + S(2) * p1 * y + S(6) * p2 * x + S(2) * s1 * x + S(4) * s2 * r2 * x;
    J0(0, 1) = S(2) * x * y * drad + S(2) * p1 * x + S(2) * p2 * y + S(2) * s1 * y + S(4) * s2 * r2 * y;
    J0(1, 0) = S(2) * x * y * drad + S(2) * p1 * x + S(2) * p2 * y + S(2) * s3 * x + S(4) * s4 * r2 * x;
    J0(1, 1) = radial + S(2) * y * y * drad + S(6) * p1 * y + S(2) * p2 * x + S(2) * s3 * y + S(4) * s4 * r2 * y;
  }
  if (k.model == DistortionModel::kTilted14 && (d[12] != 0 || d[13] != 0)) {
    const Mat3<S> M = detail::tiltMatrix<S>(S(d[12]), S(d[13]));
    const Vec3<S> v = M * Vec3<S>(xd0, yd0, S(1));
    const S inv = S(1) / v.z();
    if (J != nullptr) {
      // Quotient rule on (v0 / v2, v1 / v2) with v = M (xd0, yd0, 1).
      Mat2<S> Jt;
      for (int c = 0; c < 2; ++c) {
        Jt(0, c) = (M(0, c) - v.x() * inv * M(2, c)) * inv;
        Jt(1, c) = (M(1, c) - v.y() * inv * M(2, c)) * inv;
      }
      *J = Jt * J0;
    }
    return Vec2<S>(v.x() * inv, v.y() * inv);
  }
  if (J != nullptr) *J = J0;
  return Vec2<S>(xd0, yd0);
}

/// Projects a point in the OpenCV camera frame (metres, z forward) to pixels. The caller checks z > 0.
/// When given, `J_point` receives d(pixel)/d(point) (2x3, px per metre) and `J_intrinsics`
/// d(pixel)/d(fx, fy, cx, cy) (2x4).
template <class S>
Vec2<S> project(const CameraIntrinsics& k, const Vec3<S>& p_camera, Eigen::Matrix<S, 2, 3>* J_point = nullptr,
                Eigen::Matrix<S, 2, 4>* J_intrinsics = nullptr) {
  const S inv_z = S(1) / p_camera.z();
  const Vec2<S> xy(p_camera.x() * inv_z, p_camera.y() * inv_z);
  Mat2<S> Jd;
  const Vec2<S> d = distortNormalized<S>(k, xy, J_point != nullptr ? &Jd : nullptr);
  if (J_point != nullptr) {
    // d(xy)/d(p) = [1/z 0 -x/z; 0 1/z -y/z] (x, y normalised), scaled by the focal lengths.
    Eigen::Matrix<S, 2, 3> Jn;
    Jn << inv_z, S(0), -xy.x() * inv_z, S(0), inv_z, -xy.y() * inv_z;
    Mat2<S> F = Mat2<S>::Zero();
    F(0, 0) = S(k.fx);
    F(1, 1) = S(k.fy);
    *J_point = F * Jd * Jn;
  }
  if (J_intrinsics != nullptr) {
    *J_intrinsics << d.x(), S(0), S(1), S(0), S(0), d.y(), S(0), S(1);
  }
  return Vec2<S>(S(k.fx) * d.x() + S(k.cx), S(k.fy) * d.y() + S(k.cy));
}

/// Iteration count of undistortNormalized: fixed, so its cost is bounded. Newton's method with the analytic
/// Jacobian converges quadratically from the distorted point on every well-formed calibration; 20 steps leave
/// room for wide lenses near the corners (OpenCV's undistortPoints uses 5 fixed-point steps by default, too few
/// there).
inline constexpr int kUndistortIterations = 20;

/// Inverts the distortion: the normalised point (x/z, y/z) whose projection is `pixel`. Newton's method on
/// distort(xy) = xd with the analytic Jacobian, at most kUndistortIterations steps (stops early once the step is
/// below 1e-12 in normalised units); kNotConverged when the final residual is above `tolerance_px` or the
/// Jacobian is singular (the distortion folds there, or the point is far outside the calibrated area).
template <class S>
Expected<Vec2<S>> undistortNormalized(const CameraIntrinsics& k, const Vec2<S>& pixel, S tolerance_px = S(1e-3)) {
  const Vec2<S> xd((pixel.x() - S(k.cx)) / S(k.fx), (pixel.y() - S(k.cy)) / S(k.fy));
  if (k.model == DistortionModel::kNone) return xd;
  Vec2<S> xy = xd;
  bool singular = false;
  for (int i = 0; i < kUndistortIterations; ++i) {
    Mat2<S> J;
    const Vec2<S> err = distortNormalized<S>(k, xy, &J) - xd;
    const S det = J.determinant();
    using std::abs;
    if (!(abs(det) > S(1e-12))) {
      singular = true;
      break;
    }
    const Vec2<S> step = J.inverse() * err;
    xy -= step;
    if (!(step.squaredNorm() > S(1e-24))) break;
  }
  const Vec2<S> back = distortNormalized<S>(k, xy);
  using std::hypot;
  const S residual_px = hypot((back.x() - xd.x()) * S(k.fx), (back.y() - xd.y()) * S(k.fy));
  if (singular || !(residual_px <= tolerance_px)) {
    return std::unexpected(makeError(Errc::kNotConverged, "undistortion did not converge",
                                     "pixel (%.1f, %.1f), residual %.3g px", static_cast<double>(pixel.x()),
                                     static_cast<double>(pixel.y()), static_cast<double>(residual_px)));
  }
  return xy;
}

/// Undistorted pixel: the pixel an ideal pinhole camera with the same K would see (errors as
/// undistortNormalized).
template <class S>
Expected<Vec2<S>> undistortPixel(const CameraIntrinsics& k, const Vec2<S>& pixel, S tolerance_px = S(1e-3)) {
  auto xy = undistortNormalized<S>(k, pixel, tolerance_px);
  if (!xy) return std::unexpected(xy.error());
  return Vec2<S>(S(k.fx) * xy->x() + S(k.cx), S(k.fy) * xy->y() + S(k.cy));
}

/// Unit ray in the OpenCV camera frame through `pixel` (errors as undistortNormalized).
template <class S>
Expected<Vec3<S>> unprojectRay(const CameraIntrinsics& k, const Vec2<S>& pixel) {
  auto xy = undistortNormalized<S>(k, pixel);
  if (!xy) return std::unexpected(xy.error());
  const Vec3<S> ray = Vec3<S>(xy->x(), xy->y(), S(1)).normalized();
  return ray;
}

/// A calibration carried to another resolution, and whether the aspect ratio changed on the way.
struct ScaledIntrinsics {
  CameraIntrinsics intrinsics;
  /// True when width and height scale by different factors (more than 0.1 % apart). A sensor mode of
  /// another aspect is usually a crop, not a scale, so the result is then likely wrong: callers warn.
  bool aspect_changed = false;
  double scale_x = 1, scale_y = 1;
};

/// Scales `k` to `width_px` x `height_px` of the same sensor mode (binning or resizing): focal lengths scale
/// with the size, the principal point with the pixel edges, so cx' = (cx + 0.5) * sx - 0.5 (pixel centres at
/// integers); distortion acts on normalised coordinates and is unchanged. kInvalidArgument for a size <= 0
/// or a source calibration without a size.
[[nodiscard]] inline Expected<ScaledIntrinsics> scaleIntrinsics(const CameraIntrinsics& k, int width_px,
                                                                int height_px) {
  if (width_px <= 0 || height_px <= 0) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "target resolution must be positive", "%dx%d",
                                     width_px, height_px));
  }
  if (k.width_px <= 0 || k.height_px <= 0) {
    return std::unexpected(makeError(Errc::kInvalidArgument, "calibration has no resolution", "%dx%d",
                                     k.width_px, k.height_px));
  }
  ScaledIntrinsics out;
  out.scale_x = static_cast<double>(width_px) / k.width_px;
  out.scale_y = static_cast<double>(height_px) / k.height_px;
  out.aspect_changed = std::abs(out.scale_x / out.scale_y - 1.0) > 1e-3;
  out.intrinsics = k;
  out.intrinsics.width_px = width_px;
  out.intrinsics.height_px = height_px;
  out.intrinsics.fx = k.fx * out.scale_x;
  out.intrinsics.fy = k.fy * out.scale_y;
  out.intrinsics.cx = (k.cx + 0.5) * out.scale_x - 0.5;
  out.intrinsics.cy = (k.cy + 0.5) * out.scale_y - 0.5;
  return out;
}

/// How far outside the image the principal point may lie before validateIntrinsics rejects it, as a fraction
/// of the image size. Off-centre lenses and crops move it, but never by a quarter of the image.
inline constexpr double kPrincipalPointMargin = 0.25;

/// Checks that `k` is a usable calibration. kInvalidConfig, with the value in the context, for: a size <= 0,
/// a non-finite value, fx or fy <= 0, a principal point more than kPrincipalPointMargin of the image size
/// outside the image, non-zero coefficients past the model's count, and distortion that folds inside the
/// image. The fold test walks 64 rays out from the principal point in undistorted coordinates until the
/// distorted point first leaves the image: on the way, the radial denominator must stay positive, the distorted
/// radius must grow and the Jacobian determinant must stay positive (a non-monotonic radial function maps two
/// rays' points onto one pixel, and undistortion is then ambiguous). A model that folds back into the image
/// only beyond that exit (common in polynomial fits, e.g. PhotonVision's laptop.json) is accepted: no pixel's
/// undistortion reaches that branch, but projecting points far outside the field of view is then meaningless.
[[nodiscard]] inline Status validateIntrinsics(const CameraIntrinsics& k) {
  if (k.width_px <= 0 || k.height_px <= 0) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "image size must be positive", "%dx%d", k.width_px, k.height_px));
  }
  const double values[4] = {k.fx, k.fy, k.cx, k.cy};
  for (double v : values) {
    if (!std::isfinite(v)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "intrinsics must be finite",
                                       "fx %g fy %g cx %g cy %g", k.fx, k.fy, k.cx, k.cy));
    }
  }
  for (std::size_t i = 0; i < k.dist.size(); ++i) {
    if (!std::isfinite(k.dist[i])) {
      return std::unexpected(
          makeError(Errc::kInvalidConfig, "distortion coefficients must be finite", "coefficient %zu", i));
    }
    if (static_cast<int>(i) >= coefficientCount(k.model) && k.dist[i] != 0) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "distortion coefficient beyond the model's count",
                                       "coefficient %zu = %g, model %s", i, k.dist[i], modelName(k.model)));
    }
  }
  if (!(k.fx > 0) || !(k.fy > 0)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "focal length must be positive", "fx %g fy %g", k.fx, k.fy));
  }
  // Pixels 10x taller than wide are no camera's; the fold check below walks f_max / f_min times more steps.
  if (k.fx > 10 * k.fy || k.fy > 10 * k.fx) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "focal lengths differ by more than 10x",
                                     "fx %g fy %g", k.fx, k.fy));
  }
  const double w = k.width_px, h = k.height_px;
  if (k.cx < -kPrincipalPointMargin * w || k.cx > (1 + kPrincipalPointMargin) * w ||
      k.cy < -kPrincipalPointMargin * h || k.cy > (1 + kPrincipalPointMargin) * h) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "principal point far outside the image",
                                     "(%.1f, %.1f) for %dx%d", k.cx, k.cy, k.width_px, k.height_px));
  }
  if (k.model == DistortionModel::kNone) return {};

  // Farthest image corner from the principal point, in pixels; rays stop once the distorted point is past it.
  double max_corner_px = 0;
  for (double u : {-0.5, w - 0.5}) {
    for (double v : {-0.5, h - 0.5}) max_corner_px = std::max(max_corner_px, std::hypot(u - k.cx, v - k.cy));
  }
  // Step half a pixel of undistorted radius; allow the undistorted radius to reach 8x the distorted one
  // (strong barrel distortion), which bounds the walk at 16 * max_corner_px steps per ray.
  const double f_min = std::min(k.fx, k.fy), f_max = std::max(k.fx, k.fy);
  const double step = 0.5 / f_max;
  const int steps = static_cast<int>(std::min(1e7, std::ceil(8 * max_corner_px / f_min / step)));
  constexpr int kRays = 64;
  for (int ray = 0; ray < kRays; ++ray) {
    const double a = 2 * std::numbers::pi * ray / kRays;
    const Vec2<double> dir(std::cos(a), std::sin(a));
    double prev_r_px = 0;
    bool reached = false;
    bool was_inside = false;
    for (int i = 1; i <= steps; ++i) {
      const Vec2<double> xy = dir * (i * step);
      Mat2<double> J;
      const Vec2<double> d = distortNormalized<double>(k, xy, &J);
      const double px = k.fx * d.x() + k.cx, py = k.fy * d.y() + k.cy;
      const double r_px = std::hypot(px - k.cx, py - k.cy);
      const bool inside = px >= -0.5 && px <= w - 0.5 && py >= -0.5 && py <= h - 0.5;
      const double r2 = xy.squaredNorm();
      const double den = 1 + k.dist[5] * r2 + k.dist[6] * r2 * r2 + k.dist[7] * r2 * r2 * r2;
      if (inside && (!(den > 0) || !(r_px > prev_r_px) || !(J.determinant() > 0))) {
        return std::unexpected(makeError(Errc::kInvalidConfig, "distortion folds inside the image",
                                         "at pixel (%.0f, %.0f), undistorted radius %.3f", px, py, xy.norm()));
      }
      // The first exit ends the ray: past it the model may fold back into the image (a branch of
      // polynomial fits that no real ray reaches, and which undistortion from inside never finds).
      if (was_inside && !inside) {
        reached = true;
        break;
      }
      was_inside = was_inside || inside;
      prev_r_px = r_px;
      if (r_px > max_corner_px + 1) {
        reached = true;
        break;
      }
    }
    if (!reached && was_inside) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "distortion never reaches the image edge",
                                       "ray at %.0f deg stays inside the image", a * 180 / std::numbers::pi));
    }
  }
  return {};
}

}  // namespace fovea::geo
