// Accuracy of a reconstruction against ground truth: Sim(3) alignment (Umeyama), the registration rule, ATE, RPE
// and rotation error, on matched camera poses. The same code scores fovea's and COLMAP's models.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::sfm {

/// A similarity p' = scale * R * p + t.
struct Sim3 {
  double scale = 1;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  [[nodiscard]] Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return scale * (R * p) + t; }
};

/// The rotation R that maximises trace(R^T m), i.e. the least-squares rotation of an orthogonal Procrustes
/// problem whose correlation matrix is m: U diag(1, 1, det(U V^T)) V^T from m's SVD (the sign guard keeps it a
/// rotation, not a reflection; Umeyama 1991, eq. 39).
[[nodiscard]] inline Eigen::Matrix3d nearestRotation(const Eigen::Matrix3d& m) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d d(1, 1, 1);
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) d(2) = -1;
  return svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
}

/// The similarity (or rigid motion when `with_scale` is false) that best maps src[i] onto dst[i] in least
/// squares: Umeyama, "Least-squares estimation of transformation parameters between two point patterns",
/// PAMI 1991, eqs. 40-42 (with the reflection guard of eq. 39). Points where use[i] == 0 are ignored (an
/// empty `use` takes all). kDegenerate with fewer than 3 points or when the points are all coincident.
[[nodiscard]] inline Expected<Sim3> umeyama(std::span<const Eigen::Vector3d> src, std::span<const Eigen::Vector3d> dst,
                                            std::span<const std::uint8_t> use, bool with_scale) {
  if (src.size() != dst.size() || (!use.empty() && use.size() != src.size())) {
    return fail(Errc::kInvalidArgument, "umeyama inputs differ in length");
  }
  auto used = [&](std::size_t i) { return use.empty() || use[i] != 0; };
  Eigen::Vector3d mu_x = Eigen::Vector3d::Zero(), mu_y = Eigen::Vector3d::Zero();
  int n = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (!used(i)) continue;
    mu_x += src[i];
    mu_y += dst[i];
    ++n;
  }
  if (n < 3) return std::unexpected(makeError(Errc::kDegenerate, "alignment needs 3 or more points", "%d", n));
  mu_x /= n;
  mu_y /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var_x = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (!used(i)) continue;
    cov.noalias() += (dst[i] - mu_y) * (src[i] - mu_x).transpose();
    var_x += (src[i] - mu_x).squaredNorm();
  }
  cov /= n;
  var_x /= n;
  if (!(var_x > 1e-300)) return fail(Errc::kDegenerate, "alignment source points coincide");
  Sim3 out;
  out.R = nearestRotation(cov);
  // trace(R^T cov) is eq. 42's tr(D S): the singular values with the sign guard's flip.
  out.scale = with_scale ? (out.R.transpose() * cov).trace() / var_x : 1.0;
  out.t = mu_y - out.scale * (out.R * mu_x);
  return out;
}

/// When a registered image counts as correctly registered, after alignment: its camera centre within
/// max_position_fraction of the truth trajectory's radius (RMS distance of the true centres from their centroid)
/// and its rotation within max_rotation_rad of the truth.
struct RegistrationRule {
  double max_position_fraction = 0.05;                          ///< 5 % of the radius
  double max_rotation_rad = 2.0 * 3.14159265358979323846 / 180; ///< 2 degrees

  bool operator==(const RegistrationRule&) const = default;
};

struct TrajectoryScore {
  int images = 0;                ///< truth images
  int registered = 0;            ///< images the reconstruction posed
  int correct = 0;               ///< registered and within the rule
  double radius_m = 0;           ///< RMS distance of the true centres from their centroid (truth units)
  Sim3 alignment;                ///< estimate -> truth, fitted on the correct images' centres
  double ate_rmse_m = 0;         ///< RMS centre error over the correct images, after alignment
  double ate_fraction = 0;       ///< ate_rmse_m / radius_m
  double rotation_mean_rad = 0;  ///< mean rotation error over the correct images, after alignment
  double rotation_max_rad = 0;
  /// Mean rotation error over the correct images after the one rotation that best aligns the estimated
  /// rotations alone (orthogonal Procrustes on them). The alignment above is fitted on camera centres, so a few
  /// millimetres of centre error on a near-planar path (an orbit) tilt it and add the same error to every
  /// camera's rotation; this figure leaves that tilt out and measures the rotation estimates themselves.
  /// Reported beside rotation_mean_rad, which the rule and the targets use.
  double rotation_mean_rotations_aligned_rad = 0;
  double rpe_translation_rmse_m = 0;  ///< relative pose error between consecutive correct images (truth order)
  double rpe_rotation_mean_rad = 0;
  int rpe_pairs = 0;
};

/// Scores camera poses T_world_camera (camera -> world) of a reconstruction against the truth, image by image
/// (est[i] and truth[i] are the same image; registered[i] == 0 where the reconstruction has none). The
/// alignment is a trimmed Umeyama fit: fit on the trusted centres, drop the image that breaks the rule worst,
/// refit, until every trusted image passes; the metrics are over the images the final alignment accepts (so a
/// lost camera does not bend the others). RPE uses consecutive
/// accepted images in the given order, the estimate's relative translation scaled by the alignment.
/// kDegenerate with fewer than 3 registered images or a failed alignment.
[[nodiscard]] inline Expected<TrajectoryScore> scoreTrajectory(std::span<const geo::Pose3d> est_T_world_camera,
                                                               std::span<const geo::Pose3d> truth_T_world_camera,
                                                               std::span<const std::uint8_t> registered,
                                                               const RegistrationRule& rule,
                                                               std::span<Eigen::Vector3d> scratch_est,
                                                               std::span<Eigen::Vector3d> scratch_truth,
                                                               std::span<std::uint8_t> correct_out) {
  const std::size_t n = truth_T_world_camera.size();
  if (est_T_world_camera.size() != n || registered.size() != n || scratch_est.size() != n ||
      scratch_truth.size() != n || correct_out.size() != n) {
    return fail(Errc::kInvalidArgument, "trajectory score inputs differ in length");
  }
  TrajectoryScore score;
  score.images = static_cast<int>(n);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    scratch_est[i] = est_T_world_camera[i].t;
    scratch_truth[i] = truth_T_world_camera[i].t;
    centroid += scratch_truth[i];
    if (registered[i]) ++score.registered;
  }
  if (n == 0) return fail(Errc::kDegenerate, "no truth images");
  centroid /= static_cast<double>(n);
  for (std::size_t i = 0; i < n; ++i) score.radius_m += (scratch_truth[i] - centroid).squaredNorm();
  score.radius_m = std::sqrt(score.radius_m / static_cast<double>(n));
  auto rotationError = [&](const Sim3& a, std::size_t i) {
    const Eigen::Matrix3d R = a.R * est_T_world_camera[i].R;
    return geo::rotationAngleRad<double>(truth_T_world_camera[i].R.transpose() * R);
  };
  auto evaluateRule = [&](const Sim3& a) {
    int count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const bool ok = registered[i] && (a * scratch_est[i] - scratch_truth[i]).norm() <=
                                           rule.max_position_fraction * score.radius_m &&
                      rotationError(a, i) <= rule.max_rotation_rad;
      correct_out[i] = ok ? 1 : 0;
      count += ok ? 1 : 0;
    }
    return count;
  };
  // Trimmed fit: align on the images still trusted, drop the one that breaks the rule worst, refit; so a few
  // lost cameras cannot bend the alignment of the rest. correct_out holds the trusted set meanwhile.
  for (std::size_t i = 0; i < n; ++i) correct_out[i] = registered[i] ? 1 : 0;
  for (std::size_t round = 0; round < n; ++round) {
    auto fit = umeyama(scratch_est, scratch_truth, correct_out, true);
    if (!fit) {
      if (round == 0) return std::unexpected(fit.error());
      break;
    }
    score.alignment = *fit;
    std::size_t worst = n;
    double worst_excess = 1.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!correct_out[i]) continue;
      const double pos = (score.alignment * scratch_est[i] - scratch_truth[i]).norm() /
                         std::max(rule.max_position_fraction * score.radius_m, 1e-300);
      const double excess = std::max(pos, rotationError(score.alignment, i) / rule.max_rotation_rad);
      if (excess > worst_excess) {
        worst_excess = excess;
        worst = i;
      }
    }
    if (worst == n) break;
    correct_out[worst] = 0;
  }
  score.correct = evaluateRule(score.alignment);
  if (score.correct == 0) return score;
  double sum_sq = 0, rot_sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!correct_out[i]) continue;
    sum_sq += (score.alignment * scratch_est[i] - scratch_truth[i]).squaredNorm();
    const double r = rotationError(score.alignment, i);
    rot_sum += r;
    score.rotation_max_rad = std::max(score.rotation_max_rad, r);
  }
  score.ate_rmse_m = std::sqrt(sum_sq / score.correct);
  score.ate_fraction = score.radius_m > 0 ? score.ate_rmse_m / score.radius_m : 0;
  score.rotation_mean_rad = rot_sum / score.correct;
  // argmin over rotations Q of sum ||R_truth_i - Q R_est_i||_F^2: the nearest rotation to sum R_truth_i R_est_i^T.
  Eigen::Matrix3d rotation_correlation = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    if (correct_out[i]) rotation_correlation.noalias() += truth_T_world_camera[i].R * est_T_world_camera[i].R.transpose();
  }
  Sim3 rotations_only;
  rotations_only.R = nearestRotation(rotation_correlation);
  double rot_only_sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (correct_out[i]) rot_only_sum += rotationError(rotations_only, i);
  }
  score.rotation_mean_rotations_aligned_rad = rot_only_sum / score.correct;
  double rpe_sq = 0, rpe_rot = 0;
  std::size_t prev = n;
  for (std::size_t i = 0; i < n; ++i) {
    if (!correct_out[i]) continue;
    if (prev != n) {
      const geo::Pose3d rel_est = est_T_world_camera[prev].inverse() * est_T_world_camera[i];
      const geo::Pose3d rel_gt = truth_T_world_camera[prev].inverse() * truth_T_world_camera[i];
      rpe_sq += (score.alignment.scale * rel_est.t - rel_gt.t).squaredNorm();
      rpe_rot += geo::rotationDistanceRad(rel_est, rel_gt);
      ++score.rpe_pairs;
    }
    prev = i;
  }
  if (score.rpe_pairs > 0) {
    score.rpe_translation_rmse_m = std::sqrt(rpe_sq / score.rpe_pairs);
    score.rpe_rotation_mean_rad = rpe_rot / score.rpe_pairs;
  }
  return score;
}

}  // namespace fovea::sfm
