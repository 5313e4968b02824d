// Two-view initialisation of monocular SfM: the relative pose (OpenCV's USAC, MAGSAC++ or the "accurate"
// variant, with recoverPose's cheirality; or fovea's own five-point MSAC, which allocates nothing), and the
// first points by gated triangulation.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstdint>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/relative_pose.hpp"
#include "fovea/algo/sfm/reprojection.hpp"
#include "fovea/algo/sfm/triangulation.hpp"

namespace fovea::sfm {

enum class EssentialMethod : std::uint8_t {
  kMagsac,    ///< cv::USAC_MAGSAC (MAGSAC++): no hard threshold in the scoring
  kAccurate,  ///< cv::USAC_ACCURATE (GC-RANSAC with local optimisation)
  kFivePoint, ///< estimateRelativePose (relative_pose.hpp): five-point MSAC and refinement, no allocation
};

struct TwoViewOptions {
  EssentialMethod method = EssentialMethod::kMagsac;
  double threshold_px = 1.0;    ///< inlier threshold of the Sampson error, pixels
  double confidence = 0.999;
  int max_iterations = 1000;
  int min_inliers = 30;         ///< fewer essential-matrix inliers is "not initialised"
  int min_triangulated = 20;    ///< fewer points through the gates is "not initialised"
  TriangulationGates<double> gates{};

  bool operator==(const TwoViewOptions&) const = default;
};

/// A two-view reconstruction: camera 1 is the world frame, camera 2 sits at unit baseline (|t| = 1: monocular
/// scale is arbitrary).
struct TwoViewResult {
  geo::Pose3d T_2_1;           ///< maps points from camera 1's frame to camera 2's
  int essential_inliers = 0;   ///< inliers of the essential matrix
  int pose_inliers = 0;        ///< of those, in front of both cameras
  int triangulated = 0;        ///< of those, through the triangulation gates
  double median_angle_rad = 0; ///< median triangulation angle of the accepted points (parallax)
};

/// recoverPose's (R, t) as a pose, the baseline scaled to unit length (an essential matrix has no scale).
[[nodiscard]] inline geo::Pose3d unitBaselinePose(const cv::Matx33d& R, const cv::Vec3d& t) {
  Eigen::Matrix3d Re;
  Re << R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2);
  return geo::Pose3d(Re, Eigen::Vector3d(t(0), t(1), t(2)).normalized());
}

/// OpenCV's USAC MAGSAC++ essential matrix of n x 1 CV_64FC2 pixel arrays, bounded at `iterations` (the
/// UsacParams overload: the only one of OpenCV 4.6 that honours an iteration bound for USAC), single-threaded and
/// seeded alike on every call (the same result with any thread count around it). Writes the inlier mask.
/// Allocates internally.
[[nodiscard]] inline cv::Mat magsacEssential(const cv::Mat& m1, const cv::Mat& m2, const Pinhole<double>& K,
                                             double threshold_px, int iterations, cv::Mat& mask) {
  const cv::Mat Km(cv::Matx33d(K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1));
  const cv::Mat no_distortion = cv::Mat::zeros(1, 5, CV_64F);
  cv::UsacParams up;
  up.confidence = 0.9999;
  up.threshold = threshold_px;
  up.maxIterations = iterations;
  up.isParallel = false;
  up.loIterations = 10;
  up.loMethod = cv::LOCAL_OPTIM_SIGMA;
  up.loSampleSize = 20;
  up.neighborsSearch = cv::NEIGH_GRID;
  up.randomGeneratorState = 0;
  up.sampler = cv::SAMPLING_UNIFORM;
  up.score = cv::SCORE_METHOD_MAGSAC;
  return cv::findEssentialMat(m1, m2, Km, Km, no_distortion, no_distortion, mask, up);
}

/// OpenCV's findEssentialMat (USAC) and recoverPose: the pose, and the inliers in front of both cameras marked
/// in `accepted`. Allocates internally.
[[nodiscard]] inline Expected<RelativePose> opencvRelativePose(std::span<const Eigen::Vector2d> px1,
                                                               std::span<const Eigen::Vector2d> px2,
                                                               const Pinhole<double>& K, const TwoViewOptions& options,
                                                               std::span<std::uint8_t> accepted) {
  const std::size_t n = px1.size();
  // Views of our buffers: Eigen::Vector2d is two contiguous doubles, so the span is an n x 1 CV_64FC2 array.
  const cv::Mat m1(static_cast<int>(n), 1, CV_64FC2, const_cast<Eigen::Vector2d*>(px1.data()));
  const cv::Mat m2(static_cast<int>(n), 1, CV_64FC2, const_cast<Eigen::Vector2d*>(px2.data()));
  const cv::Matx33d Kcv(K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1);
  cv::Mat mask(static_cast<int>(n), 1, CV_8U, accepted.data());
  const int method = options.method == EssentialMethod::kMagsac ? cv::USAC_MAGSAC : cv::USAC_ACCURATE;
  const cv::Mat E = cv::findEssentialMat(m1, m2, Kcv, method, options.confidence, options.threshold_px,
                                         options.max_iterations, mask);
  if (E.rows != 3 || E.cols != 3 || mask.data != accepted.data()) {
    return fail(Errc::kDegenerate, "no essential matrix found");
  }
  RelativePose result;
  result.essential_inliers = cv::countNonZero(mask);
  // recoverPose picks, of the four decompositions of E, the one with most points in front of both cameras
  // (cheirality) and clears the mask of the others.
  cv::Matx33d R;
  cv::Vec3d t;
  result.pose_inliers = cv::recoverPose(E, m1, m2, Kcv, R, t, mask);
  if (mask.data != accepted.data()) return fail(Errc::kDegenerate, "recoverPose replaced the inlier mask");
  result.T_2_1 = unitBaselinePose(R, t);
  return result;
}

/// Initialises from matched undistorted pixels px1[i] <-> px2[i] (same intrinsics K). Writes, per match,
/// `accepted[i]` (1 when the point passed every gate) and `points_1[i]` (the point in camera 1's frame). Both
/// spans must be as long as the matches. Errors: kInvalidArgument for mismatched sizes; kDegenerate when there
/// are too few matches, inliers or triangulated points (no overlap, pure rotation, identical images: the
/// caller stays "not initialised"). OpenCV's estimators allocate internally (once per initialisation attempt,
/// not per frame); kFivePoint allocates nothing.
[[nodiscard]] inline Expected<TwoViewResult> initializeTwoView(std::span<const Eigen::Vector2d> px1,
                                                               std::span<const Eigen::Vector2d> px2,
                                                               const Pinhole<double>& K, const TwoViewOptions& options,
                                                               std::span<std::uint8_t> accepted,
                                                               std::span<Eigen::Vector3d> points_1) {
  const std::size_t n = px1.size();
  if (px2.size() != n || accepted.size() != n || points_1.size() != n) {
    return fail(Errc::kInvalidArgument, "two-view inputs and outputs differ in length");
  }
  std::fill(accepted.begin(), accepted.end(), std::uint8_t{0});
  if (n < 5 || static_cast<int>(n) < options.min_inliers) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few matches to initialise", "%zu matches", n));
  }
  TwoViewResult result;
  auto pose = options.method == EssentialMethod::kFivePoint
                  ? estimateRelativePose(px1, px2, K,
                                         RelativePoseOptions{options.threshold_px, options.confidence,
                                                             options.max_iterations},
                                         accepted)
                  : opencvRelativePose(px1, px2, K, options, accepted);
  if (!pose) return std::unexpected(pose.error());
  result.T_2_1 = pose->T_2_1;
  result.essential_inliers = pose->essential_inliers;
  result.pose_inliers = pose->pose_inliers;
  if (result.essential_inliers < options.min_inliers) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few essential-matrix inliers to initialise",
                                     "%d inliers of %zu, need %d", result.essential_inliers, n, options.min_inliers));
  }
  // Angles of the accepted points, for the median: a bounded histogram in 0.05 degree bins up to 45 degrees.
  constexpr int kBins = 900;
  constexpr double kBinRad = 0.05 * 3.14159265358979323846 / 180.0;
  std::array<int, kBins> histogram{};
  for (std::size_t i = 0; i < n; ++i) {
    if (!accepted[i]) continue;
    const TriangulationView<double> views[2] = {{geo::Pose3d(), K, px1[i]}, {result.T_2_1, K, px2[i]}};
    const TriangulatedPoint<double> tp = triangulateDlt<double>(views, options.gates);
    points_1[i] = tp.p_world;
    accepted[i] = tp.ok() ? 1 : 0;
    if (tp.ok()) {
      ++result.triangulated;
      ++histogram[static_cast<std::size_t>(std::min(kBins - 1, static_cast<int>(tp.max_angle_rad / kBinRad)))];
    }
  }
  for (int b = 0, seen = 0; b < kBins; ++b) {
    seen += histogram[static_cast<std::size_t>(b)];
    if (2 * seen >= result.triangulated) {
      result.median_angle_rad = (b + 0.5) * kBinRad;
      break;
    }
  }
  if (result.triangulated < options.min_triangulated) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few points pass the triangulation gates",
                                     "%d of %d pose inliers, need %d (too little parallax?)", result.triangulated,
                                     result.pose_inliers, options.min_triangulated));
  }
  return result;
}

}  // namespace fovea::sfm
