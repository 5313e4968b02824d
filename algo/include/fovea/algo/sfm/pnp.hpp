// Registration of a camera against known 3D points: robust PnP for the inliers and a first pose (OpenCV's EPnP
// in RANSAC, or fovea's own allocation-free P3P in MSAC), then a Levenberg-Marquardt refinement on SE(3) with
// a robust loss.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/lie.hpp"
#include "fovea/algo/sfm/p3p.hpp"
#include "fovea/algo/sfm/ransac.hpp"
#include "fovea/algo/sfm/reprojection.hpp"
#include "fovea/algo/sfm/robust_loss.hpp"

namespace fovea::sfm {

enum class PnpSolver : std::uint8_t {
  kEpnp,  ///< cv::solvePnPRansac with EPnP: allocates (the offline mapper's choice, measured there)
  kP3p,   ///< fovea's P3P in MSAC on the reprojection error: no allocation (the streaming mapper's)
};

struct PnpOptions {
  double threshold_px = 2.0;  ///< RANSAC inlier threshold and the final inlier test, pixels
  double confidence = 0.999;
  int max_iterations = 500;
  int min_inliers = 15;       ///< fewer is "not registered"
  int refine_iterations = 15;
  RobustLoss<double> loss{LossKind::kHuber, 1.0};  ///< of the refinement
  PnpSolver solver = PnpSolver::kEpnp;
  std::uint64_t seed = 0x5EED;  ///< kP3p's sample generator: the same answer on every run

  bool operator==(const PnpOptions&) const = default;
};

struct PnpResult {
  geo::Pose3d T_camera_world;
  int inliers = 0;          ///< within threshold_px of the refined pose
  double rmse_px = 0;       ///< over those inliers
};

/// Refines T_camera_world on the correspondences with `use[i] != 0` by Levenberg-Marquardt (6x6 normal
/// equations, left SE(3) update, weights rho'(s) of `loss`). Fixed size, no allocation. Returns the final cost
/// 1/2 sum rho(|r|^2).
inline double refinePose(std::span<const Eigen::Vector3d> p_world, std::span<const Eigen::Vector2d> px,
                         std::span<const std::uint8_t> use, const Pinhole<double>& K, const RobustLoss<double>& loss,
                         int iterations, geo::Pose3d& T_camera_world) {
  auto costAt = [&](const geo::Pose3d& T) {
    double c = 0;
    for (std::size_t i = 0; i < p_world.size(); ++i) {
      if (!use[i]) continue;
      bool valid = false;
      const Eigen::Vector2d r = reprojectionResidual<double>(K, T, p_world[i], px[i], nullptr, nullptr, &valid);
      if (!valid) return std::numeric_limits<double>::infinity();
      c += 0.5 * loss.evaluate(r.squaredNorm()).rho;
    }
    return c;
  };
  double cost = costAt(T_camera_world);
  double lambda = 1e-4;
  for (int it = 0; it < iterations && std::isfinite(cost); ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    Eigen::Matrix<double, 2, 6> J;
    for (std::size_t i = 0; i < p_world.size(); ++i) {
      if (!use[i]) continue;
      const Eigen::Vector2d r = reprojectionResidual<double>(K, T_camera_world, p_world[i], px[i], &J);
      const double w = loss.evaluate(r.squaredNorm()).rho1;
      H.noalias() += w * J.transpose() * J;
      g.noalias() += w * J.transpose() * r;
    }
    bool improved = false;
    for (int attempt = 0; attempt < 10 && !improved; ++attempt) {
      Eigen::Matrix<double, 6, 6> Hd = H;
      for (int k = 0; k < 6; ++k) Hd(k, k) += lambda * std::max(H(k, k), 1e-6);
      const Eigen::Matrix<double, 6, 1> dx = Hd.ldlt().solve(-g);
      geo::Pose3d T = T_camera_world;
      applyLeftIncrement<double>(T, dx);
      const double c = costAt(T);
      if (c < cost) {
        const bool tiny = cost - c <= 1e-12 * cost;
        T_camera_world = T;
        cost = c;
        lambda = std::max(lambda / 3, 1e-12);
        improved = true;
        if (tiny) return cost;
      } else {
        lambda *= 4;
      }
    }
    if (!improved) break;
  }
  return cost;
}

/// cv::solvePnPRansac with EPnP: the pose, and the RANSAC inliers marked in `inliers` (zeroed by the caller).
[[nodiscard]] inline Expected<geo::Pose3d> epnpRansac(std::span<const Eigen::Vector3d> p_world,
                                                      std::span<const Eigen::Vector2d> px, const Pinhole<double>& K,
                                                      const PnpOptions& options, std::span<std::uint8_t> inliers) {
  const std::size_t n = p_world.size();
  // Eigen::Vector3d may be padded to 32 bytes under AVX: copy into a plain cv::Mat (3 doubles per row).
  cv::Mat object(static_cast<int>(n), 1, CV_64FC3);
  cv::Mat image(static_cast<int>(n), 1, CV_64FC2);
  for (std::size_t i = 0; i < n; ++i) {
    object.at<cv::Vec3d>(static_cast<int>(i)) = cv::Vec3d(p_world[i].x(), p_world[i].y(), p_world[i].z());
    image.at<cv::Vec2d>(static_cast<int>(i)) = cv::Vec2d(px[i].x(), px[i].y());
  }
  const cv::Matx33d Kcv(K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1);
  cv::Vec3d rvec, tvec;
  cv::Mat ransac_inliers;
  const bool found = cv::solvePnPRansac(object, image, Kcv, cv::noArray(), rvec, tvec, false, options.max_iterations,
                                        static_cast<float>(options.threshold_px), options.confidence,
                                        ransac_inliers, cv::SOLVEPNP_EPNP);
  if (!found || ransac_inliers.total() < 4) return fail(Errc::kDegenerate, "PnP RANSAC found no pose");
  for (std::size_t k = 0; k < ransac_inliers.total(); ++k) {
    inliers[static_cast<std::size_t>(ransac_inliers.at<int>(static_cast<int>(k)))] = 1;
  }
  return geo::Pose3d::fromRotationVector(Eigen::Vector3d(rvec(0), rvec(1), rvec(2)),
                                         Eigen::Vector3d(tvec(0), tvec(1), tvec(2)));
}

/// P3P samples scored by MSAC on the squared reprojection error (a point behind the camera costs the
/// threshold), the adaptive iteration count from the best model's inliers: the pose, and its inliers marked in
/// `inliers` (zeroed by the caller). Fixed size, no allocation; deterministic for options.seed.
[[nodiscard]] inline Expected<geo::Pose3d> p3pRansac(std::span<const Eigen::Vector3d> p_world,
                                                     std::span<const Eigen::Vector2d> px, const Pinhole<double>& K,
                                                     const PnpOptions& options, std::span<std::uint8_t> inliers) {
  const std::size_t n = p_world.size();
  const double thr2 = options.threshold_px * options.threshold_px;
  auto squaredError = [&](const geo::Pose3d& T, std::size_t i) {
    bool valid = false;
    const Eigen::Vector2d r = reprojectionResidual<double>(K, T, p_world[i], px[i], nullptr, nullptr, &valid);
    return valid ? r.squaredNorm() : std::numeric_limits<double>::infinity();
  };
  const auto best = msacSearch<3, geo::Pose3d, 4>(
      static_cast<std::uint32_t>(n), thr2, options.confidence, options.max_iterations, options.seed,
      [&](const std::array<std::uint32_t, 3>& idx, std::array<geo::Pose3d, 4>& poses) {
        std::array<Eigen::Vector3d, 3> world, bearing;
        for (std::size_t k = 0; k < 3; ++k) {
          world[k] = p_world[idx[k]];
          bearing[k] = K.normalised(px[idx[k]]).normalized();
        }
        return solveP3p(world, bearing, poses);
      },
      squaredError);
  if (best.inliers < 4) return fail(Errc::kDegenerate, "PnP RANSAC found no pose");
  for (std::size_t i = 0; i < n; ++i) inliers[i] = squaredError(best.model, i) <= thr2 ? 1 : 0;
  return best.model;
}

/// Registers a camera from 2D-3D correspondences (undistorted pixels px[i] of points p_world[i]): EPnP in RANSAC
/// or P3P in MSAC (options.solver) for the inlier set, refinePose() on those, then the inliers re-counted at threshold_px against the
/// refined pose and written to `inliers` (same length as the inputs). Errors: kInvalidArgument for mismatched
/// lengths; kDegenerate when RANSAC finds no pose or fewer than min_inliers remain ("not registered"). With kEpnp
/// OpenCV allocates internally; kP3p allocates nothing.
[[nodiscard]] inline Expected<PnpResult> registerPnp(std::span<const Eigen::Vector3d> p_world,
                                                     std::span<const Eigen::Vector2d> px, const Pinhole<double>& K,
                                                     const PnpOptions& options, std::span<std::uint8_t> inliers) {
  const std::size_t n = p_world.size();
  if (px.size() != n || inliers.size() != n) return fail(Errc::kInvalidArgument, "PnP inputs differ in length");
  std::fill(inliers.begin(), inliers.end(), std::uint8_t{0});
  if (n < 6 || static_cast<int>(n) < options.min_inliers) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few 2D-3D matches to register", "%zu matches", n));
  }
  PnpResult result;
  auto first = options.solver == PnpSolver::kP3p ? p3pRansac(p_world, px, K, options, inliers)
                                                 : epnpRansac(p_world, px, K, options, inliers);
  if (!first) return std::unexpected(first.error());
  result.T_camera_world = *first;
  refinePose(p_world, px, inliers, K, options.loss, options.refine_iterations, result.T_camera_world);
  double sum_sq = 0;
  for (std::size_t i = 0; i < n; ++i) {
    bool valid = false;
    const Eigen::Vector2d r =
        reprojectionResidual<double>(K, result.T_camera_world, p_world[i], px[i], nullptr, nullptr, &valid);
    const bool in = valid && r.norm() <= options.threshold_px;
    inliers[i] = in ? 1 : 0;
    if (in) {
      ++result.inliers;
      sum_sq += r.squaredNorm();
    }
  }
  if (result.inliers < options.min_inliers) {
    return std::unexpected(makeError(Errc::kDegenerate, "too few PnP inliers to register", "%d of %zu, need %d",
                                     result.inliers, n, options.min_inliers));
  }
  result.rmse_px = std::sqrt(sum_sq / result.inliers);
  return result;
}

}  // namespace fovea::sfm
