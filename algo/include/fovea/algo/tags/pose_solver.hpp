// Robust Levenberg-Marquardt PnP on a robot pose over the tag corners of one or several cameras.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <bit>
#include <cmath>
#include <cstdint>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::tags {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// One camera taking part in a solve: its calibration and where it sits on the robot.
struct SolverCamera {
  const geo::CameraIntrinsics* intrinsics = nullptr;
  geo::Pose3d T_camera_robot;  ///< inverse of the board's T_robot_camera
};

/// One tag corner: where it was seen (pixels, OpenCV convention), where it is on the field, which camera saw
/// it and which tag observation (group) it belongs to, so whole tags can be dropped as outliers.
struct CornerPoint {
  geo::Vec2<double> pixel;
  geo::Vec3<double> p_field;
  std::uint16_t camera = 0;
  std::uint16_t group = 0;
};

/// Solver settings.
struct SolverConfig {
  int max_iterations = 25;
  double huber_px = 2.0;         ///< Huber loss threshold on a corner's residual norm (pixels)
  double corner_sigma_px = 1.0;  ///< assumed corner noise (1 sigma) for the covariance; inflated by the fit
  double outlier_tag_px = 4.0;   ///< a tag whose RMS residual exceeds this (and 3x the median) is dropped
  int min_tags_for_outliers = 3; ///< with fewer tags nobody can say which one is wrong

  friend bool operator==(const SolverConfig&, const SolverConfig&) = default;
};

/// The outcome of a refinement.
struct SolverResult {
  geo::Pose3d T_field_robot;
  /// Covariance of the right perturbation T_field_robot * Exp(v, w): translation v (metres) then rotation w
  /// (radians), both in the robot frame.
  Mat6 covariance = Mat6::Zero();
  double rms_px = 0;       ///< RMS corner residual over the points used
  int points_used = 0;
  int iterations = 0;
};

/// T * Exp(delta) with delta = (v, w): t += R v, R = R Exp(w) (the right perturbation the solver uses).
inline geo::Pose3d boxPlus(const geo::Pose3d& T, const Vec6& delta) {
  const Eigen::Vector3d w = delta.tail<3>();
  const double angle = w.norm();
  Eigen::Matrix3d dR = Eigen::Matrix3d::Identity();
  if (angle > 1e-15) dR = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  return geo::Pose3d(T.R * dR, T.t + T.R * delta.head<3>());
}

namespace detail {

/// T * p in scalars (the solvers' hot path; Eigen's expression templates cost 10x more in debug test builds).
inline geo::Vec3<double> apply(const geo::Pose3d& T, const geo::Vec3<double>& p) {
  const double* R = T.R.data();  // column-major
  const double x = p.x(), y = p.y(), z = p.z();
  return {R[0] * x + R[3] * y + R[6] * z + T.t.x(), R[1] * x + R[4] * y + R[7] * z + T.t.y(),
          R[2] * x + R[5] * y + R[8] * z + T.t.z()};
}

/// Projection of a camera-frame point and its 2x3 Jacobian d(pixel)/d(p_camera): analytic pinhole, the
/// distortion's 2x2 Jacobian by central differences (OpenCV models are smooth where calibrated).
inline bool projectWithJacobian(const geo::CameraIntrinsics& k, const geo::Vec3<double>& p, geo::Vec2<double>& px,
                                Eigen::Matrix<double, 2, 3>& J) {
  if (!(p.z() > 1e-6)) return false;
  const double iz = 1.0 / p.z();
  const geo::Vec2<double> xy(p.x() * iz, p.y() * iz);
  const geo::Vec2<double> d = geo::distortNormalized<double>(k, xy);
  px = geo::Vec2<double>(k.fx * d.x() + k.cx, k.fy * d.y() + k.cy);
  Eigen::Matrix2d Jd = Eigen::Matrix2d::Identity();
  if (k.model != geo::DistortionModel::kNone) {
    constexpr double h = 1e-7;
    for (int c = 0; c < 2; ++c) {
      geo::Vec2<double> a = xy, b = xy;
      a(c) += h;
      b(c) -= h;
      Jd.col(c) = (geo::distortNormalized<double>(k, a) - geo::distortNormalized<double>(k, b)) / (2 * h);
    }
  }
  Eigen::Matrix<double, 2, 3> Jn;
  Jn << iz, 0, -xy.x() * iz, 0, iz, -xy.y() * iz;
  Eigen::Matrix2d F = Eigen::Matrix2d::Zero();
  F(0, 0) = k.fx;
  F(1, 1) = k.fy;
  J = F * Jd * Jn;
  return true;
}

inline double huberCost(double e, double k) { return e <= k ? e * e : 2 * k * e - k * k; }

}  // namespace detail

/// Robust cost (sum of Huber costs of corner residual norms) of `T_field_robot` over the active points.
/// Points behind a camera cost as much as a residual of 1000 px. Summing stops once the cost passes `bound`
/// (a candidate already worse than the best one needs no exact figure).
inline double robustCost(std::span<const SolverCamera> cameras, std::span<const CornerPoint> points,
                         std::span<const std::uint8_t> group_active, const geo::Pose3d& T_field_robot,
                         double huber_px, double bound = INFINITY) {
  const geo::Pose3d T_robot_field = T_field_robot.inverse();
  double cost = 0;
  for (const CornerPoint& pt : points) {
    if (group_active[pt.group] == 0) continue;
    const SolverCamera& cam = cameras[pt.camera];
    const geo::Vec3<double> p = detail::apply(cam.T_camera_robot, detail::apply(T_robot_field, pt.p_field));
    double e = 1000.0;
    if (p.z() > 1e-6) e = (geo::project<double>(*cam.intrinsics, p) - pt.pixel).norm();
    cost += detail::huberCost(e, huber_px);
    if (cost > bound) return cost;
  }
  return cost;
}

/// refinePose's unknowns (bits 0-5: the right perturbation's v_x, v_y, v_z, w_x, w_y, w_z, in the robot frame).
inline constexpr std::uint8_t kAllDofs = 0x3F;
/// v_x and v_y only: with the seed level (roll = pitch = 0) and z = 0, the robot slides on the floor at its heading.
inline constexpr std::uint8_t kPlanarTranslation = 0x03;

/// Levenberg-Marquardt on T_field_robot from `seed`, minimising the Huber-robust reprojection error of every
/// point whose group is active (Triggs et al., "Bundle Adjustment: A Modern Synthesis", IRLS form of the
/// robust loss; Marquardt's diagonal damping). A single camera with T_camera_robot = identity solves for
/// T_field_camera, i.e. ordinary PnP; several cameras make it a generalised PnP on the robot pose. `free_dofs`
/// masks the unknowns (kAllDofs' bits): a cleared bit holds that one at the seed's value, with zero covariance
/// (kPlanarTranslation: a robot level on the floor with a known heading, only its x and y solved). Errors:
/// kDegenerate when fewer than 4 points are usable. Allocation-free.
inline Expected<SolverResult> refinePose(std::span<const SolverCamera> cameras, std::span<const CornerPoint> points,
                                         std::span<const std::uint8_t> group_active, const geo::Pose3d& seed,
                                         const SolverConfig& config, std::uint8_t free_dofs = kAllDofs) {
  auto held = [free_dofs](int i) { return (free_dofs & (1u << i)) == 0; };
  // A held unknown's row and column of the normal equations become the identity's (its step is then 0).
  auto hold = [&](Mat6& H, Vec6* g) {
    for (int i = 0; i < 6; ++i) {
      if (!held(i)) continue;
      H.row(i).setZero();
      H.col(i).setZero();
      H(i, i) = 1.0;
      if (g != nullptr) (*g)(i) = 0.0;
    }
  };
  SolverResult result;
  result.T_field_robot = seed;
  double cost = robustCost(cameras, points, group_active, seed, config.huber_px);
  double lambda = 1e-4;
  Mat6 H_last = Mat6::Zero();
  auto accumulate = [&](const geo::Pose3d& T, Mat6& H, Vec6& g, Mat6& H_unweighted, double& sq, int& used) {
    H.setZero();
    g.setZero();
    H_unweighted.setZero();
    sq = 0;
    used = 0;
    const geo::Pose3d T_robot_field = T.inverse();
    for (const CornerPoint& pt : points) {
      if (group_active[pt.group] == 0) continue;
      const SolverCamera& cam = cameras[pt.camera];
      const geo::Vec3<double> p_robot = detail::apply(T_robot_field, pt.p_field);
      const geo::Vec3<double> p_cam = detail::apply(cam.T_camera_robot, p_robot);
      geo::Vec2<double> px;
      Eigen::Matrix<double, 2, 3> Jp;
      if (!detail::projectWithJacobian(*cam.intrinsics, p_cam, px, Jp)) continue;
      // d p_robot / d(v, w) for T_field_robot * Exp(v, w): p_robot' = p_robot - v + [p_robot]x w, so with
      // A = d(pixel)/d(p_camera) * R_camera_robot (2x3): J = [-A | A [p_robot]x]. Written out in scalars: this
      // is the solver's inner loop, and Eigen's small products are slow in unoptimised test builds.
      const Eigen::Matrix<double, 2, 3> A = Jp * cam.T_camera_robot.R;
      const double px_ = p_robot.x(), py_ = p_robot.y(), pz_ = p_robot.z();
      double Jx[2][6];
      for (int row = 0; row < 2; ++row) {
        const double a0 = A(row, 0), a1 = A(row, 1), a2 = A(row, 2);
        Jx[row][0] = -a0;
        Jx[row][1] = -a1;
        Jx[row][2] = -a2;
        // A * skew(p): columns of skew(p) are (0, pz, -py), (-pz, 0, px), (py, -px, 0).
        Jx[row][3] = a1 * pz_ - a2 * py_;
        Jx[row][4] = -a0 * pz_ + a2 * px_;
        Jx[row][5] = a0 * py_ - a1 * px_;
      }
      const geo::Vec2<double> r = px - pt.pixel;
      const double e = r.norm();
      const double w = e <= config.huber_px ? 1.0 : config.huber_px / e;
      for (int i = 0; i < 6; ++i) {
        g(i) += w * (Jx[0][i] * r.x() + Jx[1][i] * r.y());
        for (int j = i; j < 6; ++j) {
          const double jj = Jx[0][i] * Jx[0][j] + Jx[1][i] * Jx[1][j];
          H(i, j) += w * jj;
          H_unweighted(i, j) += jj;
        }
      }
      sq += r.squaredNorm();
      ++used;
    }
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < i; ++j) {
        H(i, j) = H(j, i);
        H_unweighted(i, j) = H_unweighted(j, i);
      }
    }
  };
  Mat6 H, Hu;
  Vec6 g;
  double sq = 0;
  int used = 0;
  for (int it = 0; it < config.max_iterations; ++it) {
    accumulate(result.T_field_robot, H, g, Hu, sq, used);
    if (used < 4) return fail(Errc::kDegenerate, "fewer than 4 tag corners in front of the cameras");
    hold(H, &g);
    result.iterations = it + 1;
    bool improved = false;
    bool converged = false;
    while (!improved && lambda < 1e8) {
      Mat6 A = H;
      for (int i = 0; i < 6; ++i) A(i, i) += lambda * std::max(H(i, i), 1e-9);
      const Vec6 delta = A.ldlt().solve(-g);
      if (!delta.allFinite()) return fail(Errc::kDegenerate, "pose normal equations are singular");
      // Steps below a micrometre and a microradian change nothing a robot can use.
      if (delta.norm() < 1e-9) {
        converged = true;
        break;
      }
      const geo::Pose3d candidate = boxPlus(result.T_field_robot, delta);
      const double c = robustCost(cameras, points, group_active, candidate, config.huber_px);
      if (c < cost) {
        converged = cost - c < 1e-10 * (1.0 + cost) || delta.norm() < 1e-7;
        result.T_field_robot = candidate;
        cost = c;
        lambda = std::max(lambda * 0.1, 1e-12);
        improved = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved || converged) break;  // no step lowers the cost, or the last one was negligible
  }
  accumulate(result.T_field_robot, H, g, Hu, sq, used);
  H_last = Hu;
  if (used < 4) return fail(Errc::kDegenerate, "fewer than 4 tag corners in front of the cameras");
  result.points_used = used;
  result.rms_px = std::sqrt(sq / used);
  // Covariance: sigma^2 (J^T J)^-1 with sigma the larger of the configured corner noise and the fit's own
  // residual estimate (2N residuals, as many unknowns as are free); a held unknown's rows and columns are 0.
  const int dof = 2 * used - std::popcount(static_cast<unsigned>(free_dofs & kAllDofs));
  const double sigma_fit = dof > 0 ? std::sqrt(sq / dof) : config.corner_sigma_px;
  const double sigma = std::max(config.corner_sigma_px, sigma_fit);
  hold(H_last, nullptr);
  const Eigen::LDLT<Mat6> ldlt(H_last);
  result.covariance = sigma * sigma * ldlt.solve(Mat6::Identity());
  for (int i = 0; i < 6; ++i) {
    if (!held(i)) continue;
    result.covariance.row(i).setZero();
    result.covariance.col(i).setZero();
  }
  return result;
}

/// RMS reprojection error in pixels of one group (tag observation) at `T_field_robot`.
inline double groupRmsPx(std::span<const SolverCamera> cameras, std::span<const CornerPoint> points,
                         std::uint16_t group, const geo::Pose3d& T_field_robot) {
  const geo::Pose3d T_robot_field = T_field_robot.inverse();
  double sq = 0;
  int n = 0;
  for (const CornerPoint& pt : points) {
    if (pt.group != group) continue;
    const SolverCamera& cam = cameras[pt.camera];
    const geo::Vec3<double> p = detail::apply(cam.T_camera_robot, detail::apply(T_robot_field, pt.p_field));
    const double e = p.z() > 1e-6 ? (geo::project<double>(*cam.intrinsics, p) - pt.pixel).norm() : 1000.0;
    sq += e * e;
    ++n;
  }
  return n > 0 ? std::sqrt(sq / n) : 0.0;
}

}  // namespace fovea::tags
