// The relative pose of two calibrated views from matched pixels, fovea's own and allocation-free: five-point
// samples scored by LO-MSAC on the Sampson error (each new best model refitted to the matches near it), the best
// essential matrix's cheiral decomposition, then a Levenberg-Marquardt refinement of (R, t) on the inliers'
// Sampson errors with the inliers re-counted (on noisy matches the minimal sample's model is the weak link, and
// the refined one is what USAC's LO and MAGSAC++'s weighting buy over plain RANSAC). RelativePoseEstimator is
// the same search continued pass by pass (the offline mapper's probe, first pass and retry draw each sample once).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/five_point.hpp"
#include "fovea/algo/sfm/lie.hpp"
#include "fovea/algo/sfm/ransac.hpp"
#include "fovea/algo/sfm/reprojection.hpp"

namespace fovea::sfm {

struct RelativePoseOptions {
  double threshold_px = 1.0;  ///< inlier threshold of the Sampson error, pixels
  double confidence = 0.999;
  int max_iterations = 1000;
  int refine_rounds = 3;      ///< refine then re-count the inliers, this many times
  /// LO-MSAC: each new best sample's model refitted to the matches within 3, 2, then 1 thresholds of it, this
  /// many Levenberg-Marquardt iterations at each, and scored again (0: plain MSAC). On 60 % chance matches and
  /// 300 samples it keeps the search from ending on a poor minimal model: docs/SFM.md, "Session 21".
  int local_iterations = 5;
  std::uint64_t seed = 0x5EED;
  /// The inlier flags written: within threshold_px and in front of both cameras (true), or within threshold_px
  /// alone (false: the essential matrix's inliers, as MAGSAC++'s mask).
  bool flag_in_front = true;
};

struct RelativePose {
  geo::Pose3d T_2_1;          ///< x2 ~ R x1 + t, |t| = 1
  int essential_inliers = 0;  ///< within threshold_px of the refined model's epipolar geometry
  int pose_inliers = 0;       ///< of those, in front of both cameras
};

namespace relative_pose_detail {

// The epipolar error e = x2^T E x1 and the Sampson denominator |(E x1)_xy|^2 + |(E^T x2)_xy|^2: the Sampson
// distance is e / sqrt(den), in normalised units.
struct SampsonTerms {
  double e = 0, den = 0;
};

inline SampsonTerms sampsonTerms(const Eigen::Matrix3d& E, const Eigen::Vector3d& x1, const Eigen::Vector3d& x2) {
  const Eigen::Vector3d Ex1 = E * x1, Etx2 = E.transpose() * x2;
  return {x2.dot(Ex1), Ex1.head<2>().squaredNorm() + Etx2.head<2>().squaredNorm()};
}

inline double sampsonSquared(const Eigen::Matrix3d& E, const Eigen::Vector3d& x1, const Eigen::Vector3d& x2) {
  const SampsonTerms s = sampsonTerms(E, x1, x2);
  return s.den > 0 ? s.e * s.e / s.den : std::numeric_limits<double>::infinity();
}

// A pixel threshold as a squared Sampson threshold in normalised units (over the mean focal length).
inline double sampsonThreshold2(const Pinhole<double>& K, double threshold_px) {
  const double t = threshold_px / (0.5 * (K.fx_px + K.fy_px));
  return t * t;
}

// Whether the pair (x1, x2) fits T_2_1, whose essential matrix is E: its Sampson error within the threshold and,
// when `cheiral`, its point in front of both cameras.
inline bool fitsPose(const geo::Pose3d& T_2_1, const Eigen::Matrix3d& E, const Eigen::Vector3d& x1,
                     const Eigen::Vector3d& x2, double thr2, bool cheiral) {
  return sampsonSquared(E, x1, x2) <= thr2 && (!cheiral || inFrontOfBoth(T_2_1, x1, x2));
}

// Two unit vectors orthogonal to t (and to each other): the tangent plane of t's sphere.
inline Eigen::Matrix<double, 3, 2> tangentBasis(const Eigen::Vector3d& t) {
  Eigen::Index smallest = 0;
  t.cwiseAbs().minCoeff(&smallest);
  const Eigen::Vector3d b1 = t.cross(Eigen::Vector3d::Unit(smallest)).normalized();
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = b1;
  B.col(1) = t.cross(b1).normalized();
  return B;
}

// The matches as rays K^-1 (u, v, 1): from the pixels, normalised at each use (no buffer), or read from
// rays the caller normalised once (K.normalised: the same rays, without four divisions per match and model).
// The search is the same either way; its results are the same bits where the compiler fuses no multiply-adds
// (x86-64's baseline build) and agree to rounding where it fuses them differently around the inlined
// normalisation (aarch64, armhf: the test checks 1e-9).
struct PixelRays {
  std::span<const Eigen::Vector2d> px1, px2;
  const Pinhole<double>* K;
  bool sameLength() const { return px1.size() == px2.size(); }
  std::size_t size() const { return px1.size(); }
  Eigen::Vector3d first(std::size_t i) const { return K->normalised(px1[i]); }
  Eigen::Vector3d second(std::size_t i) const { return K->normalised(px2[i]); }
};

struct NormalisedRays {
  std::span<const Eigen::Vector3d> x1, x2;
  bool sameLength() const { return x1.size() == x2.size(); }
  std::size_t size() const { return x1.size(); }
  const Eigen::Vector3d& first(std::size_t i) const { return x1[i]; }
  const Eigen::Vector3d& second(std::size_t i) const { return x2[i]; }
};

template <class Rays>
double refineOnRays(const Rays& rays, std::span<const std::uint8_t> use, int iterations, geo::Pose3d& T_2_1) {
  const std::size_t n = rays.size();
  auto cost = [&](const geo::Pose3d& T) {
    const Eigen::Matrix3d E = hat<double>(T.t) * T.R;
    double c = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (use[i]) c += sampsonSquared(E, rays.first(i), rays.second(i));
    }
    return c;
  };
  double current = cost(T_2_1);
  double lambda = 1e-6;
  for (int it = 0; it < iterations && current > 0; ++it) {
    const Eigen::Matrix3d E = hat<double>(T_2_1.t) * T_2_1.R;
    const Eigen::Matrix<double, 3, 2> B = tangentBasis(T_2_1.t);
    Eigen::Matrix<double, 5, 5> H = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> g = Eigen::Matrix<double, 5, 1>::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      if (!use[i]) continue;
      const Eigen::Vector3d x1 = rays.first(i), x2 = rays.second(i);
      const SampsonTerms st = sampsonTerms(E, x1, x2);
      if (!(st.den > 0)) continue;
      const double inv_s = 1.0 / std::sqrt(st.den);
      const Eigen::Vector3d a = T_2_1.R * x1;
      // e = x2 . (t x a): de/dw = a x (x2 x t) for R <- Exp(w) R, de/dd = B^T (a x x2) for t <- t + B d.
      Eigen::Matrix<double, 5, 1> J;
      J.head<3>() = a.cross(x2.cross(T_2_1.t)) * inv_s;
      J.tail<2>() = B.transpose() * a.cross(x2) * inv_s;
      const double r = st.e * inv_s;
      H.noalias() += J * J.transpose();
      g.noalias() += J * r;
    }
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      Eigen::Matrix<double, 5, 5> A = H;
      A.diagonal() += lambda * H.diagonal().cwiseMax(1e-12);
      const Eigen::Matrix<double, 5, 1> step = A.ldlt().solve(-g);
      if (!step.allFinite()) break;
      geo::Pose3d next(so3Exp<double>(step.head<3>()) * T_2_1.R, (T_2_1.t + B * step.tail<2>()).normalized());
      const double c = cost(next);
      if (c < current) {
        const bool converged = current - c < 1e-12 * current;
        T_2_1 = next;
        current = c;
        lambda = std::max(1e-9, lambda * 0.1);
        improved = true;
        if (converged) return current;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  return current;
}

// estimateRelativePose's search over `Rays`, resumable (MsacSearch): run(m) continues the search to m samples
// in all, then refines a copy of the best, so run(100), run(300) give what estimateRelativePose with 100 and
// with 300 iterations would, for the cost of the second alone.
template <class Rays>
class RelativePoseSearch {
 public:
  RelativePoseSearch(const Rays& rays, double thr2, const RelativePoseOptions& options, std::span<std::uint8_t> inliers)
      : rays_(rays),
        thr2_(thr2),
        options_(options),
        inliers_(inliers),
        search_(static_cast<std::uint32_t>(rays.size()), thr2, options.confidence, options.seed) {}

  int drawn() const { return search_.drawn(); }

  Expected<RelativePose> run(int max_iterations) {
    const std::size_t n = rays_.size();
    if (!rays_.sameLength() || inliers_.size() != n) {
      return fail(Errc::kInvalidArgument, "relative-pose inputs differ in length");
    }
    std::fill(inliers_.begin(), inliers_.end(), std::uint8_t{0});
    if (n < 5)
      return std::unexpected(makeError(Errc::kDegenerate, "too few matches for a relative pose", "%zu matches", n));
    const auto& best = search_.run(
        max_iterations,
        [&](const std::array<std::uint32_t, 5>& idx, std::array<Eigen::Matrix3d, 10>& models) {
          FivePointSample s;
          for (std::size_t k = 0; k < 5; ++k) {
            s.x1[k] = rays_.first(idx[k]);
            s.x2[k] = rays_.second(idx[k]);
          }
          return solveFivePoint(s, models);
        },
        [&](const Eigen::Matrix3d& E, std::uint32_t i) { return sampsonSquared(E, rays_.first(i), rays_.second(i)); },
        [&](const Eigen::Matrix3d& E, Eigen::Matrix3d& improved) {
          // Local optimisation (LO+ of Lebeda, Matas and Chum 2012): the pose of E fitted to the matches within
          // 3, 2, then 1 thresholds of it, so that a model from a sample near but off the truth gathers the
          // inliers it missed; `inliers` is scratch until the end.
          if (options_.local_iterations <= 0) return false;
          geo::Pose3d T = cheiralPose(E);
          for (const double scale : {3.0, 2.0, 1.0}) {
            classify(T, false, scale);
            refineOnRays(rays_, inliers_, options_.local_iterations, T);
          }
          improved = hat<double>(T.t) * T.R;
          return true;
        });
    if (best.inliers < 5) return fail(Errc::kDegenerate, "no essential matrix found");
    geo::Pose3d T = cheiralPose(best.model);
    RelativePose result;
    for (int round = 0; round < options_.refine_rounds; ++round) {
      classify(T, false);
      refineOnRays(rays_, inliers_, 10, T);
    }
    result.T_2_1 = T;
    // Both counts in one pass (in front of both cameras is checked only within the threshold), the flags asked
    // for.
    const Eigen::Matrix3d E = hat<double>(T.t) * T.R;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d x1 = rays_.first(i), x2 = rays_.second(i);
      const bool within = sampsonSquared(E, x1, x2) <= thr2_;
      const bool in_front = within && inFrontOfBoth(T, x1, x2);
      result.essential_inliers += within ? 1 : 0;
      result.pose_inliers += in_front ? 1 : 0;
      inliers_[i] = (options_.flag_in_front ? in_front : within) ? 1 : 0;
    }
    return result;
  }

 private:
  // Flags the matches that fit T (within the threshold, and in front of both cameras when `cheiral`); counts
  // them.
  int classify(const geo::Pose3d& T, bool cheiral, double scale = 1) {
    const Eigen::Matrix3d E = hat<double>(T.t) * T.R;
    int count = 0;
    for (std::size_t i = 0; i < rays_.size(); ++i) {
      const bool in = fitsPose(T, E, rays_.first(i), rays_.second(i), scale * scale * thr2_, cheiral);
      inliers_[i] = in ? 1 : 0;
      count += in ? 1 : 0;
    }
    return count;
  }

  // Of E's four decompositions, the one with most inliers in front of both cameras.
  geo::Pose3d cheiralPose(const Eigen::Matrix3d& E) {
    geo::Pose3d T;
    int best_front = -1;
    for (const geo::Pose3d& candidate : decomposeEssential(E)) {
      const int front = classify(candidate, true);
      if (front > best_front) {
        best_front = front;
        T = candidate;
      }
    }
    return T;
  }

  Rays rays_;
  double thr2_;
  RelativePoseOptions options_;
  std::span<std::uint8_t> inliers_;
  MsacSearch<5, Eigen::Matrix3d, 10> search_;
};

}  // namespace relative_pose_detail

/// Minimises the inliers' squared Sampson errors over (R, t), |t| = 1, from T_2_1: Levenberg-Marquardt on the
/// five parameters (R <- Exp(w) R, t <- normalise(t + B d)), each Sampson denominator held for the step (the
/// error is then linear in E). Fixed size, no allocation. Returns the final sum of squared Sampson errors.
inline double refineRelativePose(std::span<const Eigen::Vector2d> px1, std::span<const Eigen::Vector2d> px2,
                                 const Pinhole<double>& K, std::span<const std::uint8_t> use, int iterations,
                                 geo::Pose3d& T_2_1) {
  return relative_pose_detail::refineOnRays(relative_pose_detail::PixelRays{px1, px2, &K}, use, iterations, T_2_1);
}

/// The relative pose of matched undistorted pixels px1[i] <-> px2[i] (same intrinsics K), writing each match's
/// final inlier flag (within threshold_px and, with flag_in_front, in front of both cameras) to `inliers`.
/// Deterministic for a given seed. Errors: kInvalidArgument for mismatched lengths; kDegenerate for fewer than five
/// matches or no model with five inliers.
[[nodiscard]] inline Expected<RelativePose> estimateRelativePose(std::span<const Eigen::Vector2d> px1,
                                                                 std::span<const Eigen::Vector2d> px2,
                                                                 const Pinhole<double>& K,
                                                                 const RelativePoseOptions& options,
                                                                 std::span<std::uint8_t> inliers) {
  using namespace relative_pose_detail;
  RelativePoseSearch<PixelRays> search(PixelRays{px1, px2, &K}, sampsonThreshold2(K, options.threshold_px), options,
                                       inliers);
  return search.run(options.max_iterations);
}

/// estimateRelativePose as a search that can be continued, on rays the caller normalised (x = K.normalised(px)
/// for each match: the answer from the pixels, to rounding, faster). run(m) gives what estimateRelativePose with
/// options.max_iterations = m would; a later run with a larger m continues the same search rather than
/// starting again (a probe, then a full search, then a retry cost the retry alone). The spans must outlive it.
class RelativePoseEstimator {
 public:
  /// Errors (from run): kInvalidArgument for spans of different lengths.
  RelativePoseEstimator(std::span<const Eigen::Vector3d> x1, std::span<const Eigen::Vector3d> x2,
                        const Pinhole<double>& K, const RelativePoseOptions& options, std::span<std::uint8_t> inliers)
      : search_(relative_pose_detail::NormalisedRays{x1, x2},
                relative_pose_detail::sampsonThreshold2(K, options.threshold_px), options, inliers) {}

  [[nodiscard]] Expected<RelativePose> run(int max_iterations) { return search_.run(max_iterations); }

  int drawn() const { return search_.drawn(); }  ///< five-point samples drawn so far

 private:
  relative_pose_detail::RelativePoseSearch<relative_pose_detail::NormalisedRays> search_;
};

}  // namespace fovea::sfm
