// From tag detections to poses: per-tag IPPE, the robot's pose on the field from one or several cameras.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <span>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "fovea/algo/tags/ippe_square.hpp"
#include "fovea/algo/tags/pose_solver.hpp"
#include "fovea/algo/tags/tag_detection.hpp"

namespace fovea::tags {

/// One detection with its per-tag pose.
struct TagObservation {
  TagDetection det;
  bool pose_valid = false;     ///< false when IPPE failed (degenerate corners); then poses are identity
  SquarePose ippe;             ///< both IPPE solutions, best first
  Pose3d T_camera_tag;         ///< best solution, WPILib tag frame in the OpenCV camera frame
  Pose3d T_camera_tag_alt;     ///< the other solution
  double ambiguity = 1.0;      ///< best / alternative reprojection error
  const geo::FieldTag* field_tag = nullptr;  ///< the layout's tag with this ID, null when absent
  bool used = false;           ///< took part in the last field solve (not dropped as an outlier)
};

/// What the estimator may assume about the robot, to choose between the two poses of a lone tag.
struct PosePrior {
  bool has_gyro_yaw = false;  ///< the robot published its gyro heading (MegaTag2's idea)
  double gyro_yaw_rad = 0;    ///< robot yaw in the field frame
  bool has_last = false;      ///< a recent field pose
  geo::Pose3d last_T_field_robot;
  // Always used as the last resort: the robot stands level on the floor (z = 0, roll = pitch = 0).
};

/// How a lone tag's pose was chosen.
enum class PoseChoice : std::uint8_t {
  kMultiTag,   ///< two or more tags: no choice needed
  kBestError,  ///< one tag, not ambiguous: the lower reprojection error
  kGyroYaw,    ///< one ambiguous tag: floor prior plus the gyro's yaw (and the last pose when known)
  kLastPose,   ///< one ambiguous tag: floor prior plus the last pose
  kFloor,      ///< one ambiguous tag: the solution that puts the robot level on the floor
  /// one tag and EstimatorConfig::gyro_constrained: the robot level on the floor at the gyro's heading, only its
  /// x and y solved from the corners (Limelight's MegaTag2); the flip chosen as above only seeds it
  kGyroConstrained,
};

[[nodiscard]] constexpr const char* poseChoiceName(PoseChoice c) {
  switch (c) {
    case PoseChoice::kMultiTag: return "multi_tag";
    case PoseChoice::kBestError: return "best_error";
    case PoseChoice::kGyroYaw: return "gyro_yaw";
    case PoseChoice::kLastPose: return "last_pose";
    case PoseChoice::kFloor: return "floor";
    case PoseChoice::kGyroConstrained:
      return "gyro_constrained";
  }
  return "unknown";
}

/// The std-dev of what a solve held rather than measured (a lone tag with gyro_constrained: z, roll, pitch and
/// the gyro's own heading): "no information", as a pose estimator such as WPILib's takes it (robot code using
/// Limelight's MegaTag2 sets the heading's to 9999999 itself). Not 0: that would claim the heading exact.
inline constexpr double kHeldStdDev = 1e6;

/// One-sigma uncertainties of T_field_robot: translation in the field frame (metres), rotation about the
/// field's axes (radians, small-angle).
struct PoseStdDevs {
  double x_m = 0, y_m = 0, z_m = 0, roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
};

/// The robot's pose on the field from one solve.
struct FieldPose {
  bool valid = false;
  geo::Pose3d T_field_camera;  ///< the (first) camera's pose
  geo::Pose3d T_field_robot;
  geo::Pose2<double> robot_2d;  ///< the seed team's x, y, yaw
  int tags_used = 0;
  int tags_dropped = 0;         ///< removed as outliers
  int cameras_used = 0;
  double rms_px = 0;
  PoseStdDevs std_devs;
  PoseChoice choice = PoseChoice::kMultiTag;
  bool has_alternative = false;     ///< a lone tag: the other solution is reported too
  geo::Pose3d T_field_robot_alt;
  double ambiguity = 0;             ///< of the lone tag (0 for multi-tag)
  /// A lone tag's flips both turned the robot further than gyro_max_disagreement_rad from the gyro's heading (for
  /// an ambiguous tag; with gyro_constrained for any lone tag, or its corners did not fit the heading): the gyro
  /// was not used (it is not aligned to the field, e.g. zeroed facing the other alliance).
  bool gyro_rejected = false;
};

/// Estimator settings.
struct EstimatorConfig {
  double tag_size_m = 0.1651;        ///< outer black-border edge (2024: 6.5 in)
  double ambiguity_threshold = 0.2;  ///< above: a lone tag's flip is ambiguous (PhotonVision, WPILib)
  /// A gyro heading further than this from both of a lone tag's flips is not used to choose between them.
  double gyro_max_disagreement_rad = 20.0 * geo::kRadPerDeg;
  /// A lone tag with a gyro heading (within gyro_max_disagreement_rad of either flip's): the robot's rotation is
  /// the heading's (level on the floor, z = 0) and only x, y are solved. Far more precise at range, where a
  /// lone tag's rotation is poorly seen, but the heading's error goes straight into the position (1 deg at 9 m
  /// is 16 cm sideways): for a gyro that is aligned to the field. Off by default.
  bool gyro_constrained = false;
  double gyro_constrained_max_rms_px = 2.0;  ///< ... kept only when the corners fit it this well (RMS)
  SolverConfig solver{};

  friend bool operator==(const EstimatorConfig&, const EstimatorConfig&) = default;
};

[[nodiscard]] inline Status validate(const EstimatorConfig& c) {
  if (!(c.tag_size_m > 0) || !std::isfinite(c.tag_size_m)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "tag size must be > 0 m", "%g", c.tag_size_m));
  }
  if (!(c.ambiguity_threshold > 0 && c.ambiguity_threshold <= 1)) {
    return std::unexpected(
        makeError(Errc::kInvalidConfig, "ambiguity threshold must be in (0, 1]", "%g", c.ambiguity_threshold));
  }
  if (!(c.gyro_max_disagreement_rad > 0 && c.gyro_max_disagreement_rad <= std::numbers::pi)) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "gyro disagreement limit must be in (0, 180] deg", "%g rad",
                                     c.gyro_max_disagreement_rad));
  }
  if (!(c.solver.huber_px > 0) || !(c.solver.corner_sigma_px > 0) || !(c.solver.outlier_tag_px > 0) ||
      c.solver.max_iterations < 1) {
    return fail(Errc::kInvalidConfig, "solver settings must be positive");
  }
  return {};
}

/// Per-tag IPPE for every detection into `out` (cleared first; `out`'s capacity must be at least the
/// detections'). `layout` may be null. Allocation-free.
inline void solveTagPoses(const geo::CameraIntrinsics& k, std::span<const TagDetection> detections,
                          const geo::FieldLayout* layout, double tag_size_m, FixedVector<TagObservation>& out) {
  out.clear();
  const Pose3d T_square_tag(R_square_tag(), Vec3<double>::Zero());
  for (const TagDetection& d : detections) {
    TagObservation* o = out.emplace_back();
    if (o == nullptr) return;  // counted by out.dropped()
    o->det = d;
    o->field_tag = layout != nullptr ? layout->find(d.id) : nullptr;
    auto pose = solveIppeSquare(k, d.corners_px, tag_size_m);
    if (!pose) continue;
    o->pose_valid = true;
    o->ippe = *pose;
    o->T_camera_tag = pose->T_camera_square[0] * T_square_tag;
    o->T_camera_tag_alt = pose->T_camera_square[1] * T_square_tag;
    o->ambiguity = pose->ambiguity();
  }
}

/// The tags one camera saw in one frame, for a (multi-camera) field solve.
struct CameraTags {
  const geo::CameraIntrinsics* intrinsics = nullptr;
  geo::Pose3d T_robot_camera;
  std::int64_t capture_us = 0;
  std::span<TagObservation> observations;
};

/// Preallocated buffers of field solves; sized once for `max_tags` tag observations over all cameras.
class FieldSolver {
 public:
  FieldSolver() = default;
  FieldSolver(int max_tags, int max_cameras)
      : points_(static_cast<std::size_t>(max_tags) * 4),
        active_(static_cast<std::size_t>(max_tags)),
        group_obs_(static_cast<std::size_t>(max_tags)),
        cameras_(static_cast<std::size_t>(max_cameras)) {}

  /// The robot's pose from every layout tag of every camera in `views` whose capture time is within
  /// `window_us` of the newest (all of them when window_us < 0). One tag: both IPPE solutions, chosen with
  /// `prior`, then refined. Several: every tag's IPPE solutions seed, the best (robust cost over all corners)
  /// is refined with Levenberg-Marquardt (the alternative flip of a tag seeds only when that tag is ambiguous), and a tag whose RMS residual is an outlier is dropped and the solve
  /// repeated. Marks `used` on the observations. Returns an invalid FieldPose when no layout tag was seen or
  /// the solve failed. Allocation-free.
  FieldPose solve(std::span<const CameraTags> views, const EstimatorConfig& config, const PosePrior& prior,
                  std::int64_t window_us = -1) {
    FieldPose out;
    points_.clear();
    active_.clear();
    group_obs_.clear();
    cameras_.clear();
    std::int64_t newest_us = 0;
    bool any = false;
    for (const CameraTags& v : views) {
      if (!any || v.capture_us > newest_us) newest_us = v.capture_us;
      any = true;
    }
    for (std::size_t c = 0; c < views.size(); ++c) {
      const CameraTags& v = views[c];
      for (TagObservation& o : v.observations) o.used = false;
      if (window_us >= 0 && newest_us - v.capture_us > window_us) continue;
      const auto cam_index = static_cast<std::uint16_t>(cameras_.size());
      if (!cameras_.push_back({v.intrinsics, v.T_robot_camera.inverse()})) break;
      bool camera_has_tags = false;
      for (TagObservation& o : v.observations) {
        if (o.field_tag == nullptr || !o.pose_valid) continue;
        const auto group = static_cast<std::uint16_t>(group_obs_.size());
        if (!group_obs_.push_back({&o, cam_index, &v})) break;
        active_.push_back(1);
        for (int i = 0; i < 4; ++i) {
          points_.push_back({o.det.corners_px[static_cast<std::size_t>(i)],
                             o.field_tag->T_field_tag * tagCorner(i, config.tag_size_m), cam_index, group});
        }
        camera_has_tags = true;
      }
      if (camera_has_tags) ++out.cameras_used;
    }
    if (group_obs_.empty()) return out;

    const std::span<const SolverCamera> cams = cameras_.span();
    const std::span<const CornerPoint> pts = points_.span();
    auto candidate = [&](std::size_t g, int solution) {
      const GroupRef& ref = group_obs_[g];
      const Pose3d& T_camera_tag = solution == 0 ? ref.obs->T_camera_tag : ref.obs->T_camera_tag_alt;
      return ref.obs->field_tag->T_field_tag * T_camera_tag.inverse() * cameras_[ref.camera].T_camera_robot;
    };

    Pose3d seed, constrained_seed;
    bool try_constrained = false;
    if (group_obs_.size() == 1) {
      const TagObservation& o = *group_obs_[0].obs;
      const Pose3d best = candidate(0, 0), alt = candidate(0, 1);
      out.has_alternative = true;
      out.ambiguity = o.ambiguity;
      out.choice = PoseChoice::kBestError;
      bool take_alt = false;
      auto gyro_off = [&](double yaw_rad) { return std::abs(geo::wrapAngleRad(yaw_rad - prior.gyro_yaw_rad)); };
      auto yaw = [](const Pose3d& T) { return geo::rpyFromRotation<double>(T.R).z(); };
      // A gyro that agrees with neither flip is not aligned to the field (zeroed facing the other alliance, or
      // drifted): it is left out, and the result says so.
      const bool gyro_agrees =
          prior.has_gyro_yaw && std::min(gyro_off(yaw(best)), gyro_off(yaw(alt))) <= config.gyro_max_disagreement_rad;
      if (o.ambiguity > config.ambiguity_threshold) {
        // The two IPPE flips mirror the tag about an axis across the line of sight: a flip about a horizontal
        // axis moves the camera up or down and tilts the robot (the floor sees it), a flip about a vertical
        // axis swings the robot's heading (the gyro sees it). So the priors add up: floor always, then the
        // gyro's yaw (when it agrees with a flip: else it would pick one by its error) and the last pose where
        // known. Units: metres + radians (0.5 m per radian for tilts).
        const bool use_gyro = gyro_agrees;
        out.gyro_rejected = prior.has_gyro_yaw && !use_gyro;
        auto score = [&](const Pose3d& T) {
          const Vec3<double> rpy = geo::rpyFromRotation<double>(T.R);
          double cost = std::abs(T.t.z()) + 0.5 * (std::abs(rpy.x()) + std::abs(rpy.y()));
          if (use_gyro) cost += gyro_off(rpy.z());
          if (prior.has_last) {
            cost += (T.t - prior.last_T_field_robot.t).norm() + 0.5 * geo::rotationDistanceRad(T, prior.last_T_field_robot);
          }
          return cost;
        };
        out.choice = use_gyro ? PoseChoice::kGyroYaw : prior.has_last ? PoseChoice::kLastPose : PoseChoice::kFloor;
        take_alt = score(alt) < score(best);
      }
      seed = take_alt ? alt : best;
      out.T_field_robot_alt = take_alt ? best : alt;
      // MegaTag2: the heading fixes the rotation when it agrees with a flip (at range the flips' own headings
      // are poor, so either will do); the corners then decide whether it fits them.
      if (config.gyro_constrained && prior.has_gyro_yaw) {
        try_constrained = gyro_agrees;
        out.gyro_rejected = !gyro_agrees;
        constrained_seed = Pose3d(Eigen::AngleAxisd(prior.gyro_yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                                  geo::Vec3<double>(seed.t.x(), seed.t.y(), 0.0));
      }
    } else {
      out.choice = PoseChoice::kMultiTag;
    }

    for (;;) {
      if (group_obs_.size() > 1) seed = bestSeed(cams, pts, config, candidate);
      // The constrained solve is kept when the corners fit it (a heading the image contradicts leaves a residual
      // far above the noise); else the free solve, and the gyro counts as rejected.
      auto refined = try_constrained
                         ? refinePose(cams, pts, active_.span(), constrained_seed, config.solver, kPlanarTranslation)
                         : refinePose(cams, pts, active_.span(), seed, config.solver);
      if (try_constrained) {
        if (refined && refined->rms_px <= config.gyro_constrained_max_rms_px) {
          out.choice = PoseChoice::kGyroConstrained;
        } else {
          out.gyro_rejected = true;
          refined = refinePose(cams, pts, active_.span(), seed, config.solver);
        }
      }
      if (!refined) return out;
      // Outlier tags: the worst tag's RMS residual above the absolute limit and 3x the median of the others.
      int n_active = 0;
      for (std::uint8_t a : active_) n_active += a;
      if (n_active >= config.solver.min_tags_for_outliers) {
        std::array<double, 64> rms{};  // a median over at most 64 tags is plenty
        int n = 0;
        std::size_t worst = 0;
        double worst_rms = -1;
        for (std::size_t g = 0; g < group_obs_.size(); ++g) {
          if (active_[g] == 0) continue;
          const double r = groupRmsPx(cams, pts, static_cast<std::uint16_t>(g), refined->T_field_robot);
          if (n < static_cast<int>(rms.size())) rms[static_cast<std::size_t>(n++)] = r;
          if (r > worst_rms) {
            worst_rms = r;
            worst = g;
          }
        }
        std::nth_element(rms.begin(), rms.begin() + n / 2, rms.begin() + n);
        const double median = rms[static_cast<std::size_t>(n / 2)];
        if (worst_rms > config.solver.outlier_tag_px && worst_rms > 3.0 * median) {
          active_[worst] = 0;
          ++out.tags_dropped;
          continue;
        }
      }
      fill(out, *refined);
      if (out.choice == PoseChoice::kGyroConstrained) {
        // Held, not measured: the heading is the robot's own, z and the tilts the floor's.
        out.std_devs.z_m = out.std_devs.roll_rad = out.std_devs.pitch_rad = out.std_devs.yaw_rad = kHeldStdDev;
      }
      break;
    }
    for (std::size_t g = 0; g < group_obs_.size(); ++g) {
      if (active_[g] != 0) {
        group_obs_[g].obs->used = true;
        ++out.tags_used;
      }
    }
    // The first camera that took part gives T_field_camera.
    out.T_field_camera = out.T_field_robot * cameras_[0].T_camera_robot.inverse();
    out.valid = true;
    return out;
  }

 private:
  struct GroupRef {
    TagObservation* obs = nullptr;
    std::uint16_t camera = 0;
    const CameraTags* view = nullptr;
  };

  template <class Candidate>
  Pose3d bestSeed(std::span<const SolverCamera> cams, std::span<const CornerPoint> pts, const EstimatorConfig& config,
                  Candidate&& candidate) const {
    Pose3d best;
    double best_cost = INFINITY;
    for (std::size_t g = 0; g < group_obs_.size(); ++g) {
      if (active_[g] == 0) continue;
      // The alternative flip only where it is plausible: a clear best solution is seldom the wrong one, and
      // a wrong seed is still caught because every tag gets a say.
      const int solutions = group_obs_[g].obs->ambiguity > config.ambiguity_threshold ? 2 : 1;
      for (int s = 0; s < solutions; ++s) {
        const Pose3d T = candidate(g, s);
        const double c = robustCost(cams, pts, active_.span(), T, config.solver.huber_px, best_cost);
        if (c < best_cost) {
          best_cost = c;
          best = T;
        }
      }
    }
    return best;
  }

  static void fill(FieldPose& out, const SolverResult& r) {
    out.T_field_robot = r.T_field_robot;
    out.robot_2d = geo::toPose2(r.T_field_robot);
    out.rms_px = r.rms_px;
    const Eigen::Matrix3d& R = r.T_field_robot.R;
    const Eigen::Matrix3d Ct = R * r.covariance.topLeftCorner<3, 3>() * R.transpose();
    const Eigen::Matrix3d Cw = R * r.covariance.bottomRightCorner<3, 3>() * R.transpose();
    out.std_devs = {std::sqrt(std::max(0.0, Ct(0, 0))), std::sqrt(std::max(0.0, Ct(1, 1))),
                    std::sqrt(std::max(0.0, Ct(2, 2))), std::sqrt(std::max(0.0, Cw(0, 0))),
                    std::sqrt(std::max(0.0, Cw(1, 1))), std::sqrt(std::max(0.0, Cw(2, 2)))};
  }

  FixedVector<CornerPoint> points_;
  FixedVector<std::uint8_t> active_;
  FixedVector<GroupRef> group_obs_;
  FixedVector<SolverCamera> cameras_;
};

}  // namespace fovea::tags
