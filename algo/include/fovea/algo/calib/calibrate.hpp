// Intrinsic calibration from board views: OpenCV's calibrateCamera (Zhang's method + Levenberg-Marquardt),
// per-view and per-corner residuals, and robust re-calibration that drops views with outlier error.
#pragma once

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <string>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"

namespace fovea::calib {

/// The corners of one view: board points (metres, board frame, z = 0) and where they were seen (pixels).
/// This is an offline tool: views are ordinary vectors, sized by the detector.
struct ViewObservation {
  std::vector<cv::Point3f> object;
  std::vector<cv::Point2f> image;
};

/// How to calibrate.
struct CalibrationOptions {
  geo::DistortionModel model = geo::DistortionModel::kRadTan5;
  bool fix_principal_point = false;  ///< keep (cx, cy) at the image centre (CALIB_FIX_PRINCIPAL_POINT)
  bool fix_aspect_ratio = false;     ///< keep fx = fy (CALIB_FIX_ASPECT_RATIO with a square initial guess)
  bool zero_tangent = false;         ///< p1 = p2 = 0 (CALIB_ZERO_TANGENT_DIST)
  int min_views = 6;                 ///< fewer usable views is an error: 6 views constrain 4 + 5 unknowns well
  /// A view is an outlier when its RMS is above outlier_factor x the median view RMS and above
  /// outlier_floor_px (a view at 0.4 px next to a median of 0.1 px is not worth dropping).
  double outlier_factor = 3.0;
  double outlier_floor_px = 1.0;
  int max_rounds = 3;  ///< calibrate, drop outliers, re-calibrate: at most this many calibrations

  friend bool operator==(const CalibrationOptions&, const CalibrationOptions&) = default;
};

/// What became of one view.
struct ViewResult {
  double rms_px = 0;                    ///< reprojection RMS of the view's corners under the final model
  bool used = false;                    ///< whether the view was in the final calibration
  int dropped_in_round = 0;             ///< 0 when used, else the round (1-based) after which it was dropped
  std::vector<cv::Point2f> residual_px; ///< observed minus projected, per corner, under the final model
  cv::Vec3d rvec, tvec;                 ///< board pose T_camera_board (Rodrigues vector, metres)
};

/// The outcome of a calibration.
struct CalibrationResult {
  geo::CameraIntrinsics intrinsics;
  double rms_px = 0;  ///< RMS over all corners of the used views (OpenCV's definition)
  std::vector<ViewResult> views;  ///< same order as the input
  int rounds = 0;                 ///< calibrations run
  int used_views = 0;
};

namespace detail {

inline int cvFlags(const CalibrationOptions& o) {
  int flags = 0;
  if (o.fix_principal_point) flags |= cv::CALIB_FIX_PRINCIPAL_POINT;
  if (o.fix_aspect_ratio) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  if (o.zero_tangent) flags |= cv::CALIB_ZERO_TANGENT_DIST;
  switch (o.model) {
    case geo::DistortionModel::kNone:
      flags |= cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3;
      break;
    case geo::DistortionModel::kRadTan5: break;
    case geo::DistortionModel::kRational8: flags |= cv::CALIB_RATIONAL_MODEL; break;
    case geo::DistortionModel::kThinPrism12: flags |= cv::CALIB_RATIONAL_MODEL | cv::CALIB_THIN_PRISM_MODEL; break;
    case geo::DistortionModel::kTilted14:
      flags |= cv::CALIB_RATIONAL_MODEL | cv::CALIB_THIN_PRISM_MODEL | cv::CALIB_TILTED_MODEL;
      break;
  }
  return flags;
}

// Residuals and RMS of one view under `k` and the view's pose.
inline void measureView(const geo::CameraIntrinsics& k, const ViewObservation& view, ViewResult& out) {
  cv::Matx33d R;
  cv::Rodrigues(out.rvec, R);
  out.residual_px.resize(view.object.size());
  double sum_sq = 0;
  for (std::size_t i = 0; i < view.object.size(); ++i) {
    const cv::Vec3d p = R * cv::Vec3d(view.object[i].x, view.object[i].y, view.object[i].z) + out.tvec;
    const geo::Vec2<double> px = geo::project<double>(k, geo::Vec3<double>(p[0], p[1], p[2]));
    const cv::Point2f r(static_cast<float>(view.image[i].x - px.x()), static_cast<float>(view.image[i].y - px.y()));
    out.residual_px[i] = r;
    sum_sq += static_cast<double>(r.x) * r.x + static_cast<double>(r.y) * r.y;
  }
  out.rms_px = view.object.empty() ? 0 : std::sqrt(sum_sq / static_cast<double>(view.object.size()));
}

}  // namespace detail

/// Calibrates a camera of `width_px` x `height_px` from `views`. Each round runs cv::calibrateCamera on the
/// views still in, measures every view's RMS (views already dropped get their pose from cv::solvePnP, so
/// the report shows how they fit the final model), and drops the views whose RMS is an outlier (see
/// CalibrationOptions); rounds stop when nothing is dropped, after max_rounds, or when dropping would leave
/// fewer than min_views. Errors: kInvalidArgument for bad sizes or a view whose point lists differ in length
/// or have fewer than 4 points; kDegenerate when fewer than min_views views are given or OpenCV fails;
/// kInvalidConfig when the fitted model fails geo::validateIntrinsics (typically distortion that folds
/// inside the image because the image edges had no corners).
[[nodiscard]] inline Expected<CalibrationResult> calibrateViews(const std::vector<ViewObservation>& views,
                                                                int width_px, int height_px,
                                                                const CalibrationOptions& options) {
  if (width_px <= 0 || height_px <= 0) {
    return std::unexpected(
        makeError(Errc::kInvalidArgument, "image size must be positive", "%dx%d", width_px, height_px));
  }
  for (std::size_t i = 0; i < views.size(); ++i) {
    if (views[i].object.size() != views[i].image.size() || views[i].object.size() < 4) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "a view needs as many image as board points, >= 4",
                                       "view %zu: %zu board, %zu image points", i, views[i].object.size(),
                                       views[i].image.size()));
    }
  }
  if (static_cast<int>(views.size()) < options.min_views) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few usable views to calibrate",
                                     "%zu views, need at least %d", views.size(), options.min_views));
  }
  CalibrationResult result;
  result.views.resize(views.size());
  std::vector<bool> in(views.size(), true);
  const int flags = detail::cvFlags(options);
  const int coefficients = std::max(5, geo::coefficientCount(options.model));
  for (int round = 1; round <= std::max(1, options.max_rounds); ++round) {
    std::vector<std::vector<cv::Point3f>> object;
    std::vector<std::vector<cv::Point2f>> image;
    std::vector<std::size_t> index;
    for (std::size_t i = 0; i < views.size(); ++i) {
      if (!in[i]) continue;
      object.push_back(views[i].object);
      image.push_back(views[i].image);
      index.push_back(i);
    }
    cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
    K.at<double>(0, 2) = 0.5 * (width_px - 1);
    K.at<double>(1, 2) = 0.5 * (height_px - 1);
    cv::Mat D = cv::Mat::zeros(1, coefficients, CV_64F);
    std::vector<cv::Mat> rvecs, tvecs;
    double rms = 0;
    // OpenCV reports bad input (e.g. a degenerate initial homography) by exception; this is its edge.
    try {
      rms = cv::calibrateCamera(object, image, cv::Size(width_px, height_px), K, D, rvecs, tvecs, flags,
                                cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
    } catch (const cv::Exception& e) {
      return std::unexpected(makeError(Errc::kDegenerate, "cv::calibrateCamera failed", "%s", e.err.c_str()));
    }
    ++result.rounds;
    geo::CameraIntrinsics& k = result.intrinsics;
    k = {};
    k.width_px = width_px;
    k.height_px = height_px;
    k.fx = K.at<double>(0, 0);
    k.fy = K.at<double>(1, 1);
    k.cx = K.at<double>(0, 2);
    k.cy = K.at<double>(1, 2);
    k.model = options.model;
    for (int i = 0; i < geo::coefficientCount(options.model); ++i) k.dist[i] = D.at<double>(0, i);
    result.rms_px = rms;
    for (std::size_t j = 0; j < index.size(); ++j) {
      ViewResult& v = result.views[index[j]];
      v.rvec = cv::Vec3d(rvecs[j].at<double>(0), rvecs[j].at<double>(1), rvecs[j].at<double>(2));
      v.tvec = cv::Vec3d(tvecs[j].at<double>(0), tvecs[j].at<double>(1), tvecs[j].at<double>(2));
      v.used = true;
      v.dropped_in_round = 0;
    }
    for (std::size_t i = 0; i < views.size(); ++i) {
      ViewResult& v = result.views[i];
      if (!in[i]) {
        cv::solvePnP(views[i].object, views[i].image, K, D, v.rvec, v.tvec);
        v.used = false;
      }
      detail::measureView(k, views[i], v);
    }
    // Outliers among the used views, against the median used-view RMS.
    std::vector<double> used_rms;
    for (std::size_t i = 0; i < views.size(); ++i) {
      if (in[i]) used_rms.push_back(result.views[i].rms_px);
    }
    std::nth_element(used_rms.begin(), used_rms.begin() + used_rms.size() / 2, used_rms.end());
    const double median = used_rms[used_rms.size() / 2];
    const double limit = std::max(options.outlier_factor * median, options.outlier_floor_px);
    std::vector<std::size_t> outliers;
    for (std::size_t i = 0; i < views.size(); ++i) {
      if (in[i] && result.views[i].rms_px > limit) outliers.push_back(i);
    }
    const int remaining = static_cast<int>(used_rms.size() - outliers.size());
    if (outliers.empty() || remaining < options.min_views || round == options.max_rounds) break;
    for (std::size_t i : outliers) {
      in[i] = false;
      result.views[i].dropped_in_round = round;
    }
  }
  result.used_views = static_cast<int>(std::count(in.begin(), in.end(), true));
  auto valid = geo::validateIntrinsics(result.intrinsics);
  if (!valid) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "the calibrated model is not usable",
                                     "%s (%s); add views with the board near the image edges, or use fewer "
                                     "coefficients", valid.error().message, valid.error().context.data()));
  }
  return result;
}

}  // namespace fovea::calib
