// fovea's bundle adjustment: Levenberg-Marquardt over camera poses and 3D points with the Schur complement on
// fixed-size 6x6 pose and 3x3 point blocks, robust losses, fixed poses, and all storage sized once at creation.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/dense_cholesky.hpp"
#include "fovea/algo/sfm/lie.hpp"
#include "fovea/algo/sfm/reprojection.hpp"
#include "fovea/algo/sfm/robust_loss.hpp"

namespace fovea::sfm {

/// How many cameras (posed images), points and observations one problem may hold. Storage for all of them and
/// for the solver's workspace is taken once, in BundleAdjuster::create(); solve() then allocates nothing.
/// The reduced camera system is dense: (6 * max_cameras)^2 scalars, 295 KB in double for the default 32.
struct BundleAdjusterCapacity {
  int max_cameras = 32;          // a local window of 7 keyframes plus the fixed ones that see its points
  int max_points = 2048;         // ~300 landmarks per keyframe over the window
  int max_observations = 16384;  // 2048 points seen by 8 cameras on average
  /// Parts each solve's work is cut into (1 to BundleAdjuster::kMaxJobs), run by BaOptions::run_jobs: the
  /// points in contiguous ranges of about equal observations. The result depends on `jobs` (the order of the
  /// sums), never on how many threads run them. Each job past the first holds its own camera blocks and its own
  /// copy of the reduced camera system: (6 * max_cameras)^2 scalars more per job.
  int jobs = 1;

  bool operator==(const BundleAdjusterCapacity&) const = default;
};

/// Why solve() stopped.
enum class BaTermination : std::uint8_t {
  kFunctionTolerance,   ///< an accepted step lowered the cost by less than function_tolerance (relative)
  kGradientTolerance,   ///< the largest gradient component fell below gradient_tolerance
  kParameterTolerance,  ///< the step became shorter than parameter_tolerance (relative to the parameters)
  kMaxIterations,       ///< max_iterations linear solves were made
  kNoVariables,         ///< every camera and point is fixed (or unobserved): nothing to optimise
  kLinearSolverFailure, ///< the damped system stayed indefinite up to the largest damping
};

constexpr const char* baTerminationName(BaTermination t) {
  switch (t) {
    case BaTermination::kFunctionTolerance: return "function-tolerance";
    case BaTermination::kGradientTolerance: return "gradient-tolerance";
    case BaTermination::kParameterTolerance: return "parameter-tolerance";
    case BaTermination::kMaxIterations: return "max-iterations";
    case BaTermination::kNoVariables: return "no-variables";
    case BaTermination::kLinearSolverFailure: return "linear-solver-failure";
  }
  return "unknown";
}

/// Runs job(context, k) for every k in [0, jobs), in any order and on any threads, and returns when all are done
/// (the offline mapper passes one over cv::parallel_for_). The jobs write disjoint memory.
using BaRunJobs = void (*)(int jobs, void* context, void (*job)(void* context, int k));

/// Solver settings. The defaults are Ceres' (Solver::Options, LEVENBERG_MARQUARDT), so a comparison with the
/// same settings compares algorithms, not tolerances.
template <class S>
struct BaOptions {
  int max_iterations = 50;            ///< linear solves, accepted or rejected (Ceres counts the same way)
  RobustLoss<S> loss{};               ///< applied to every observation's squared pixel error
  S initial_lambda = S(1e-4);         ///< damping, relative to diag(J^T J); Ceres' initial trust radius 1e4
  S function_tolerance = S(1e-6);     ///< stop when an accepted step lowers the cost by less than this fraction
  S gradient_tolerance = S(1e-10);    ///< stop when max |gradient| is below this (cost units per parameter unit)
  S parameter_tolerance = S(1e-8);    ///< stop when |step| < tol * (|x| + tol), |x| over translations and points
  S min_diagonal = S(1e-6);           ///< clamp of diag(J^T J) in the damping (Ceres' min_lm_diagonal)
  S max_diagonal = S(1e32);           ///< Ceres' max_lm_diagonal
  S max_lambda = S(1e32);             ///< give up (kLinearSolverFailure) beyond this damping
  BaRunJobs run_jobs = nullptr;       ///< runs the capacity's jobs in parallel; null: one after another, here

  bool operator==(const BaOptions&) const = default;
};

/// What one solve() did.
template <class S>
struct BaSummary {
  S initial_cost = S(0);  ///< 1/2 sum rho(|r|^2) before the first step, px^2
  S final_cost = S(0);    ///< the same after the last accepted step
  int iterations = 0;     ///< linear solves made
  int successful_steps = 0;
  int variable_cameras = 0;
  int variable_points = 0;
  int used_observations = 0;     ///< observations in the cost
  int skipped_observations = 0;  ///< disabled, or behind their camera when solve() started
  BaTermination termination = BaTermination::kMaxIterations;

  /// True when a tolerance was met (not out of iterations, not a solver failure).
  [[nodiscard]] bool converged() const {
    return termination == BaTermination::kFunctionTolerance || termination == BaTermination::kGradientTolerance ||
           termination == BaTermination::kParameterTolerance || termination == BaTermination::kNoVariables;
  }
};

/// Bundle adjustment of poses T_camera_world (world -> camera, OpenCV camera axes) and points p_world, from
/// pixel observations on ideal pinhole cameras (undistort them first). Minimises 1/2 sum rho(|r|^2) with
/// r = pi(K, T_camera_world * p_world) - observed_px.
///
/// Method: Levenberg-Marquardt (Marquardt 1963; the damping schedule of Nielsen 1999, as Ceres uses it) on the
/// normal equations of the iteratively reweighted problem (weights rho'(s)), with the points eliminated by the
/// Schur complement (Triggs et al. 2000, "Bundle Adjustment - A Modern Synthesis", sec. 6.1): per point a 3x3
/// block V, per camera a 6x6 block U, per observation a 6x3 block W; the reduced camera system
/// S = U - W V^-1 W^T is dense (6 x variable cameras) and solved by Cholesky, then the points by back
/// substitution. Poses move on SE(3) by the left update T <- Exp(xi) T, xi = (rho, omega).
///
/// Gauge: monocular bundle adjustment is defined up to a similarity. Fix at least one camera (and the scale,
/// e.g. a second camera, or accept that the damping holds the free scale where it is). Fixed cameras still
/// constrain the points they see: that is how a local window is held by older keyframes.
///
/// Memory: create() allocates everything; clear(), add*() and solve() allocate nothing (a runner given in
/// BaOptions::run_jobs may; the streaming mapper passes none). Not thread-safe; solve() is, given a runner, parallel
/// inside.
template <class S>
class BundleAdjuster {
 public:
  using Pose = geo::Pose3<S>;
  using Mat66 = Eigen::Matrix<S, 6, 6>;
  using Mat63 = Eigen::Matrix<S, 6, 3>;
  using Mat33 = Eigen::Matrix<S, 3, 3>;
  using V6 = Vec6<S>;
  using V3 = Vec3<S>;
  using V2 = Vec2<S>;

  /// Largest max_cameras accepted: the dense reduced system of 6 * 512 rows is 75 MB in double already.
  static constexpr int kMaxCamerasLimit = 512;
  /// Largest BundleAdjusterCapacity::jobs accepted.
  static constexpr int kMaxJobs = 16;

  BundleAdjuster() = default;
  BundleAdjuster(BundleAdjuster&&) noexcept = default;
  BundleAdjuster& operator=(BundleAdjuster&&) noexcept = default;

  /// Allocates storage for `capacity`. kInvalidConfig when a capacity is not positive or max_cameras is above
  /// kMaxCamerasLimit.
  [[nodiscard]] static Expected<BundleAdjuster> create(const BundleAdjusterCapacity& capacity) {
    if (capacity.max_cameras <= 0 || capacity.max_points <= 0 || capacity.max_observations <= 0) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "bundle adjuster capacities must be positive",
                                       "cameras %d, points %d, observations %d", capacity.max_cameras,
                                       capacity.max_points, capacity.max_observations));
    }
    if (capacity.max_cameras > kMaxCamerasLimit) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "bundle adjuster max_cameras too large",
                                       "%d > %d", capacity.max_cameras, kMaxCamerasLimit));
    }
    if (capacity.jobs < 1 || capacity.jobs > kMaxJobs) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "bundle adjuster jobs out of range", "%d (1 to %d)",
                                       capacity.jobs, kMaxJobs));
    }
    BundleAdjuster ba;
    ba.capacity_ = capacity;
    const auto nc = static_cast<std::size_t>(capacity.max_cameras);
    const auto np = static_cast<std::size_t>(capacity.max_points);
    const auto no = static_cast<std::size_t>(capacity.max_observations);
    ba.cameras_ = FixedVector<CameraSlot>(nc);
    ba.points_ = FixedVector<PointSlot>(np);
    ba.observations_ = FixedVector<ObservationSlot>(no);
    fill(ba.camera_var_, nc, -1);
    fill(ba.pose_backup_, nc, Pose());
    fill(ba.U_, nc, Mat66::Zero().eval());
    fill(ba.gc_, nc, V6::Zero().eval());
    const auto extra_jobs = static_cast<std::size_t>(capacity.jobs - 1);
    fill(ba.job_U_, extra_jobs * nc, Mat66::Zero().eval());
    fill(ba.job_gc_, extra_jobs * nc, V6::Zero().eval());
    fill(ba.job_reduced_, extra_jobs * 36 * nc * nc, S(0));
    fill(ba.job_rhs_, extra_jobs * 6 * nc, S(0));
    fill(ba.V_, np, Mat33::Zero().eval());
    fill(ba.Vinv_, np, Mat33::Zero().eval());
    fill(ba.gp_, np, V3::Zero().eval());
    fill(ba.dp_, np, V3::Zero().eval());
    fill(ba.point_backup_, np, V3::Zero().eval());
    fill(ba.point_var_, np, std::uint8_t{0});
    fill(ba.point_obs_begin_, np + 1, 0);
    fill(ba.point_obs_, no, 0);
    fill(ba.obs_used_, no, std::uint8_t{0});
    fill(ba.W_, no, Mat63::Zero().eval());
    const std::size_t n = 6 * nc;
    fill(ba.reduced_, n * n, S(0));
    fill(ba.rhs_, n, S(0));
    fill(ba.dc_, n, S(0));
    return ba;
  }

  /// Forgets the problem, keeps the storage.
  void clear() {
    cameras_.clear();
    points_.clear();
    observations_.clear();
  }

  /// Adds a camera with pose T_camera_world and intrinsics; its index, or kCapacity when full.
  [[nodiscard]] Expected<int> addCamera(const Pose& T_camera_world, const Pinhole<S>& K, bool fixed = false) {
    if (cameras_.emplace_back(CameraSlot{T_camera_world, K, fixed}) == nullptr) {
      return std::unexpected(makeError(Errc::kCapacity, "bundle adjuster camera capacity reached", "%d cameras",
                                       capacity_.max_cameras));
    }
    return static_cast<int>(cameras_.size()) - 1;
  }

  /// Adds a point in world coordinates; its index, or kCapacity when full.
  [[nodiscard]] Expected<int> addPoint(const V3& p_world, bool fixed = false) {
    if (points_.emplace_back(PointSlot{p_world, fixed}) == nullptr) {
      return std::unexpected(makeError(Errc::kCapacity, "bundle adjuster point capacity reached", "%d points",
                                       capacity_.max_points));
    }
    return static_cast<int>(points_.size()) - 1;
  }

  /// Adds the undistorted pixel where `camera` sees `point`; its index, kInvalidArgument for an unknown camera or
  /// point or a non-finite pixel, kCapacity when full.
  [[nodiscard]] Expected<int> addObservation(int camera, int point, const V2& observed_px) {
    if (camera < 0 || camera >= cameraCount() || point < 0 || point >= pointCount()) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "observation of an unknown camera or point",
                                       "camera %d of %d, point %d of %d", camera, cameraCount(), point,
                                       pointCount()));
    }
    if (!observed_px.allFinite()) return fail(Errc::kInvalidArgument, "observation pixel is not finite");
    if (observations_.emplace_back(ObservationSlot{camera, point, observed_px, true}) == nullptr) {
      return std::unexpected(makeError(Errc::kCapacity, "bundle adjuster observation capacity reached",
                                       "%d observations", capacity_.max_observations));
    }
    return static_cast<int>(observations_.size()) - 1;
  }

  [[nodiscard]] int cameraCount() const { return static_cast<int>(cameras_.size()); }
  [[nodiscard]] int pointCount() const { return static_cast<int>(points_.size()); }
  [[nodiscard]] int observationCount() const { return static_cast<int>(observations_.size()); }
  [[nodiscard]] const BundleAdjusterCapacity& capacity() const { return capacity_; }

  [[nodiscard]] const Pose& pose(int camera) const { return cameras_[index(camera)].T_camera_world; }
  [[nodiscard]] const V3& point(int p) const { return points_[index(p)].p_world; }
  [[nodiscard]] const Pinhole<S>& intrinsics(int camera) const { return cameras_[index(camera)].K; }
  [[nodiscard]] bool cameraFixed(int camera) const { return cameras_[index(camera)].fixed; }
  void setPose(int camera, const Pose& T_camera_world) { cameras_[index(camera)].T_camera_world = T_camera_world; }
  void setCameraFixed(int camera, bool fixed) { cameras_[index(camera)].fixed = fixed; }
  void setPoint(int p, const V3& p_world) { points_[index(p)].p_world = p_world; }
  void setPointFixed(int p, bool fixed) { points_[index(p)].fixed = fixed; }
  /// A disabled observation (an outlier) stays stored but leaves the cost.
  void setObservationEnabled(int o, bool enabled) { observations_[index(o)].enabled = enabled; }
  [[nodiscard]] bool observationEnabled(int o) const { return observations_[index(o)].enabled; }
  [[nodiscard]] int observationCamera(int o) const { return observations_[index(o)].camera; }
  [[nodiscard]] int observationPoint(int o) const { return observations_[index(o)].point; }

  /// Residual of observation `o` in pixels at the current estimate; `valid` false when behind its camera.
  [[nodiscard]] V2 residualPx(int o, bool* valid = nullptr) const {
    const ObservationSlot& ob = observations_[index(o)];
    const CameraSlot& cam = cameras_[index(ob.camera)];
    return reprojectionResidual<S>(cam.K, cam.T_camera_world, points_[index(ob.point)].p_world, ob.observed_px,
                                   nullptr, nullptr, valid);
  }

  /// 1/2 sum rho(|r|^2) over enabled observations in front of their cameras, at the current estimate.
  [[nodiscard]] S cost(const RobustLoss<S>& loss) const {
    S total = S(0);
    for (const ObservationSlot& ob : observations_) {
      if (!ob.enabled) continue;
      const CameraSlot& cam = cameras_[index(ob.camera)];
      bool valid = false;
      const V2 r = reprojectionResidual<S>(cam.K, cam.T_camera_world, points_[index(ob.point)].p_world,
                                           ob.observed_px, nullptr, nullptr, &valid);
      if (valid) total += S(0.5) * loss.evaluate(r.squaredNorm()).rho;
    }
    return total;
  }

  /// Bytes of storage this adjuster holds (problem and workspace), for the start-up arena report.
  [[nodiscard]] std::size_t arenaBytes() const { return arenaBytesFor(capacity_); }

  /// What create(capacity) takes, without taking it (sizing pools to a memory budget).
  [[nodiscard]] static std::size_t arenaBytesFor(const BundleAdjusterCapacity& capacity) {
    const auto nc = static_cast<std::size_t>(capacity.max_cameras);
    const auto np = static_cast<std::size_t>(capacity.max_points);
    const auto no = static_cast<std::size_t>(capacity.max_observations);
    const auto extra_jobs = static_cast<std::size_t>(std::max(0, capacity.jobs - 1));
    return nc * (sizeof(CameraSlot) + sizeof(int) + sizeof(Pose) + sizeof(Mat66) + sizeof(V6)) +
           extra_jobs * (nc * (sizeof(Mat66) + sizeof(V6)) + (36 * nc * nc + 6 * nc) * sizeof(S)) +
           np * (sizeof(PointSlot) + 2 * sizeof(Mat33) + 3 * sizeof(V3) + 1 + sizeof(int)) + sizeof(int) +
           no * (sizeof(ObservationSlot) + sizeof(int) + 1 + sizeof(Mat63)) + (36 * nc * nc + 12 * nc) * sizeof(S);
  }

  /// Runs Levenberg-Marquardt from the current estimate and leaves the best estimate in place. Observations
  /// disabled or behind their camera at the start are skipped for the whole solve; a step that would put a
  /// used observation behind its camera is rejected like a cost increase. kBadInput when the initial cost is
  /// not finite (a non-finite pose, point or intrinsic). Allocates nothing.
  [[nodiscard]] Expected<BaSummary<S>> solve(const BaOptions<S>& options) {
    BaSummary<S> summary;
    prepare(summary);
    // Below this a job is too short for the runner's hand-off (each iteration runs five rounds of jobs); the
    // jobs then run here, with the same result.
    constexpr int kParallelMinObservations = 4096;
    run_jobs_ = summary.used_observations >= kParallelMinObservations ? options.run_jobs : nullptr;
    const S initial = linearize(options.loss);
    if (!std::isfinite(initial)) {
      return fail(Errc::kBadInput, "bundle adjustment initial cost is not finite");
    }
    summary.initial_cost = initial;
    summary.final_cost = initial;
    if (num_variable_cameras_ == 0 && summary.variable_points == 0) {
      summary.termination = BaTermination::kNoVariables;
      return summary;
    }
    S cost_now = initial;
    S lambda = options.initial_lambda;
    S nu = S(2);
    summary.termination = BaTermination::kMaxIterations;
    while (summary.iterations < options.max_iterations) {
      if (gradientMaxNorm() <= options.gradient_tolerance) {
        summary.termination = BaTermination::kGradientTolerance;
        break;
      }
      ++summary.iterations;
      if (!computeStep(lambda, options)) {
        lambda *= nu;
        nu *= S(2);
        if (lambda > options.max_lambda) {
          summary.termination = BaTermination::kLinearSolverFailure;
          break;
        }
        continue;
      }
      const S step_norm = stepNorm();
      if (step_norm <= options.parameter_tolerance * (parameterNorm() + options.parameter_tolerance)) {
        summary.termination = BaTermination::kParameterTolerance;
        break;
      }
      const S predicted = predictedDecrease(lambda, options);
      applyStep();
      const S cost_new = evaluateUsedCost(options.loss);
      const S rho = (cost_now - cost_new) / predicted;
      // Ceres' min_relative_decrease: a step must deliver at least 1e-3 of the decrease the model promised.
      if (std::isfinite(cost_new) && predicted > S(0) && rho > S(1e-3)) {
        const S relative_decrease = (cost_now - cost_new) / std::max(cost_now, std::numeric_limits<S>::min());
        cost_now = cost_new;
        ++summary.successful_steps;
        const S two_rho_minus_one = S(2) * rho - S(1);
        lambda *= std::max(S(1) / S(3), S(1) - two_rho_minus_one * two_rho_minus_one * two_rho_minus_one);
        nu = S(2);
        if (relative_decrease <= options.function_tolerance) {
          summary.termination = BaTermination::kFunctionTolerance;
          break;
        }
        static_cast<void>(linearize(options.loss));
      } else {
        restoreStep();
        lambda *= nu;
        nu *= S(2);
        if (lambda > options.max_lambda) {
          summary.termination = BaTermination::kLinearSolverFailure;
          break;
        }
      }
    }
    summary.final_cost = cost_now;
    return summary;
  }

 private:
  struct CameraSlot {
    Pose T_camera_world;
    Pinhole<S> K;
    bool fixed = false;
  };
  struct PointSlot {
    V3 p_world;
    bool fixed = false;
  };
  struct ObservationSlot {
    int camera = 0;
    int point = 0;
    V2 observed_px;
    bool enabled = true;
  };

  template <class T>
  static void fill(FixedVector<T>& v, std::size_t count, const T& value) {
    v = FixedVector<T>(count);
    for (std::size_t i = 0; i < count; ++i) v.push_back(value);
  }

  static std::size_t index(int i) { return static_cast<std::size_t>(i); }

  // Numbers the variable cameras, marks the observations in use and groups them by point (a counting sort into
  // point_obs_), and decides which points are variable (not fixed, at least one used observation).
  void prepare(BaSummary<S>& summary) {
    num_variable_cameras_ = 0;
    for (std::size_t c = 0; c < cameras_.size(); ++c) {
      camera_var_[c] = cameras_[c].fixed ? -1 : num_variable_cameras_++;
    }
    const std::size_t np = points_.size();
    for (std::size_t p = 0; p <= np; ++p) point_obs_begin_[p] = 0;
    summary.used_observations = 0;
    summary.skipped_observations = 0;
    for (std::size_t o = 0; o < observations_.size(); ++o) {
      const ObservationSlot& ob = observations_[o];
      bool valid = false;
      if (ob.enabled) static_cast<void>(residualPx(static_cast<int>(o), &valid));
      obs_used_[o] = valid ? 1 : 0;
      if (valid) {
        ++point_obs_begin_[index(ob.point) + 1];
        ++summary.used_observations;
      } else {
        ++summary.skipped_observations;
      }
    }
    for (std::size_t p = 0; p < np; ++p) point_obs_begin_[p + 1] += point_obs_begin_[p];
    // The offsets double as write cursors: after the fill each holds its point's end, which is the next
    // point's begin, so one shift restores them.
    for (std::size_t o = 0; o < observations_.size(); ++o) {
      if (!obs_used_[o]) continue;
      const std::size_t p = index(observations_[o].point);
      point_obs_[index(point_obs_begin_[p])] = static_cast<int>(o);
      ++point_obs_begin_[p];
    }
    for (std::size_t p = np; p > 0; --p) point_obs_begin_[p] = point_obs_begin_[p - 1];
    point_obs_begin_[0] = 0;
    summary.variable_points = 0;
    for (std::size_t p = 0; p < np; ++p) {
      const bool var = !points_[p].fixed && point_obs_begin_[p + 1] > point_obs_begin_[p];
      point_var_[p] = var ? 1 : 0;
      if (var) ++summary.variable_points;
    }
    summary.variable_cameras = num_variable_cameras_;
    // Job k takes the points from where the used observations before them reach k / jobs of all of them.
    const int jobs = capacity_.jobs;
    const auto used = static_cast<long long>(summary.used_observations);
    job_point_begin_[0] = 0;
    std::size_t p = 0;
    for (int k = 1; k < jobs; ++k) {
      const long long target = used * k / jobs;
      while (p < np && point_obs_begin_[p] < target) ++p;
      job_point_begin_[static_cast<std::size_t>(k)] = static_cast<int>(p);
    }
    job_point_begin_[static_cast<std::size_t>(jobs)] = static_cast<int>(np);
  }

  // Runs f(k) for k in [0, capacity_.jobs): through run_jobs_ when there is one, else in order here.
  template <class F>
  void runJobs(F&& f) const {
    const int jobs = capacity_.jobs;
    if (run_jobs_ == nullptr || jobs == 1) {
      for (int k = 0; k < jobs; ++k) f(k);
      return;
    }
    using Fn = std::remove_reference_t<F>;
    run_jobs_(jobs, const_cast<void*>(static_cast<const void*>(&f)),
              [](void* context, int k) { (*static_cast<Fn*>(context))(k); });
  }

  // The points of job k: [first, second).
  [[nodiscard]] std::pair<std::size_t, std::size_t> jobPoints(int k) const {
    return {index(job_point_begin_[index(k)]), index(job_point_begin_[index(k) + 1])};
  }

  // Evaluates the cost and builds the normal-equation blocks U, g_c, V, g_p, W of the reweighted problem at the
  // current estimate. Every used observation is in front of its camera here (prepare() checked the start, and
  // steps that break it are rejected), so the Jacobians exist. Job k goes through its points' observations:
  // V, g_p and W are the point's own; job 0 adds into U and g_c, job k > 0 into its own blocks, summed after in
  // job order.
  S linearize(const RobustLoss<S>& loss) {
    const auto nv = static_cast<std::size_t>(num_variable_cameras_);
    std::array<S, kMaxJobs> job_cost{};
    runJobs([&](int k) {
      Mat66* U = k == 0 ? U_.data() : job_U_.data() + (index(k) - 1) * nv;
      V6* gc = k == 0 ? gc_.data() : job_gc_.data() + (index(k) - 1) * nv;
      for (std::size_t v = 0; v < nv; ++v) {
        U[v].setZero();
        gc[v].setZero();
      }
      S total = S(0);
      Eigen::Matrix<S, 2, 6> Jc;
      Eigen::Matrix<S, 2, 3> Jp;
      const auto [first, last] = jobPoints(k);
      for (std::size_t p = first; p < last; ++p) {
        V_[p].setZero();
        gp_[p].setZero();
        for (int i = point_obs_begin_[p]; i < point_obs_begin_[p + 1]; ++i) {
          const std::size_t o = index(point_obs_[index(i)]);
          const ObservationSlot& ob = observations_[o];
          const CameraSlot& cam = cameras_[index(ob.camera)];
          bool valid = false;
          const V2 r =
              reprojectionResidual<S>(cam.K, cam.T_camera_world, points_[p].p_world, ob.observed_px, &Jc, &Jp, &valid);
          if (!valid) {
            total = std::numeric_limits<S>::infinity();
            continue;
          }
          const LossValue<S> lv = loss.evaluate(r.squaredNorm());
          total += S(0.5) * lv.rho;
          const S w = lv.rho1;
          const int v = camera_var_[index(ob.camera)];
          if (v >= 0) {
            addWeightedAtB<6, 6>(Jc.data(), Jc.data(), w, U[index(v)].data());
            addWeightedAtR<6>(Jc.data(), r, w, gc[index(v)].data());
          }
          if (point_var_[p]) {
            addWeightedAtB<3, 3>(Jp.data(), Jp.data(), w, V_[p].data());
            addWeightedAtR<3>(Jp.data(), r, w, gp_[p].data());
            if (v >= 0) {
              W_[o].setZero();
              addWeightedAtB<6, 3>(Jc.data(), Jp.data(), w, W_[o].data());
            }
          }
        }
      }
      job_cost[index(k)] = total;
    });
    S total = S(0);
    for (int k = 0; k < capacity_.jobs; ++k) {
      total += job_cost[index(k)];
      if (k == 0) continue;
      for (std::size_t v = 0; v < nv; ++v) {
        U_[v] += job_U_[(index(k) - 1) * nv + v];
        gc_[v] += job_gc_[(index(k) - 1) * nv + v];
      }
    }
    return std::isfinite(total) ? total : std::numeric_limits<S>::infinity();
  }

  // The cost over the used observations, +infinity when one of them is behind its camera.
  S evaluateUsedCost(const RobustLoss<S>& loss) const {
    std::array<S, kMaxJobs> job_cost{};
    runJobs([&](int k) {
      S total = S(0);
      const auto [first, last] = jobPoints(k);
      for (std::size_t p = first; p < last && std::isfinite(total); ++p) {
        for (int i = point_obs_begin_[p]; i < point_obs_begin_[p + 1]; ++i) {
          bool valid = false;
          const V2 r = residualPx(point_obs_[index(i)], &valid);
          if (!valid) {
            total = std::numeric_limits<S>::infinity();
            break;
          }
          total += S(0.5) * loss.evaluate(r.squaredNorm()).rho;
        }
      }
      job_cost[index(k)] = total;
    });
    S total = S(0);
    for (int k = 0; k < capacity_.jobs; ++k) total += job_cost[index(k)];
    return total;
  }

  S gradientMaxNorm() const {
    S m = S(0);
    for (int v = 0; v < num_variable_cameras_; ++v) m = std::max(m, gc_[index(v)].cwiseAbs().maxCoeff());
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (point_var_[p]) m = std::max(m, gp_[p].cwiseAbs().maxCoeff());
    }
    return m;
  }

  S damp(S diagonal, const BaOptions<S>& options) const {
    return std::clamp(diagonal, options.min_diagonal, options.max_diagonal);
  }

  // out += w A^T B for column-major 2xRA and 2xRB Jacobians into a column-major RA x RB block; and
  // out += w A^T r. Scalar loops for the same reason as subtractOuter.
  template <int RA, int RB>
  static void addWeightedAtB(const S* a, const S* b, S w, S* out) {
    for (int c = 0; c < RB; ++c) {
      const S b0 = w * b[2 * c], b1 = w * b[2 * c + 1];
      for (int r = 0; r < RA; ++r) out[c * RA + r] += a[2 * r] * b0 + a[2 * r + 1] * b1;
    }
  }
  template <int RA>
  static void addWeightedAtR(const S* a, const V2& r, S w, S* out) {
    const S r0 = w * r.x(), r1 = w * r.y();
    for (int k = 0; k < RA; ++k) out[k] += a[2 * k] * r0 + a[2 * k + 1] * r1;
  }

  // dst -= Y * W^T for two column-major 6x3 blocks, into a row-major 6x6 block of row stride `stride`. The
  // hottest loop of the solver (track length squared per point), written on scalars: it is as fast as Eigen's
  // product when optimised, and tens of times faster in the unoptimised builds the tests also run in.
  static void subtractOuter(const Mat63& Y, const Mat63& W, S* dst, std::size_t stride) {
    const S* y = Y.data();
    const S* w = W.data();
    for (int r = 0; r < 6; ++r) {
      S* row = dst + static_cast<std::size_t>(r) * stride;
      const S y0 = y[r], y1 = y[6 + r], y2 = y[12 + r];
      for (int c = 0; c < 6; ++c) row[c] -= y0 * w[c] + y1 * w[6 + c] + y2 * w[12 + c];
    }
  }

  // Solves (H + lambda D) dx = -g through the Schur complement on the points. False when the reduced camera
  // system (or a point block) is not positive definite at this damping. Three rounds of jobs, each over its
  // points: the point blocks' inverses, the reduced system (each job's share summed apart, then added: each
  // point's data is read once, where a split by rows read it once per camera and lost to the cache on 70 000
  // observations), and after the Cholesky solve the points' back substitution.
  bool computeStep(S lambda, const BaOptions<S>& options) {
    const int n = 6 * num_variable_cameras_;
    const auto stride = static_cast<std::size_t>(n);
    S* A = reduced_.data();
    using BlockMap = Eigen::Map<Eigen::Matrix<S, 6, 6, Eigen::RowMajor>, 0, Eigen::OuterStride<>>;
    auto block = [&](int a, int b) {
      return BlockMap(A + static_cast<std::size_t>(6 * a) * stride + static_cast<std::size_t>(6 * b),
                      Eigen::OuterStride<>(n));
    };
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j <= i; ++j) A[static_cast<std::size_t>(i) * stride + static_cast<std::size_t>(j)] = S(0);
    }
    for (int v = 0; v < num_variable_cameras_; ++v) {
      BlockMap d = block(v, v);
      d = U_[index(v)];
      for (int k = 0; k < 6; ++k) d(k, k) += lambda * damp(U_[index(v)](k, k), options);
      Eigen::Map<V6>(rhs_.data() + 6 * v) = -gc_[index(v)];
    }
    // Pass 1: Vinv and q = Vinv (-g_p), kept in dp_ until pass 3 overwrites it with the step.
    std::array<std::uint8_t, kMaxJobs> job_ok{};
    runJobs([&](int k) {
      job_ok[index(k)] = 1;
      const auto [first, last] = jobPoints(k);
      for (std::size_t p = first; p < last; ++p) {
        if (!point_var_[p]) continue;
        Mat33 Vd = V_[p];
        for (int d = 0; d < 3; ++d) Vd(d, d) += lambda * damp(V_[p](d, d), options);
        const S det = Vd.determinant();
        if (!(det > S(0)) || !std::isfinite(det)) {
          job_ok[index(k)] = 0;
          return;
        }
        Vinv_[p] = Vd.inverse();
        dp_[p] = Vinv_[p] * (-gp_[p]);
      }
    });
    for (int k = 0; k < capacity_.jobs; ++k) {
      if (!job_ok[index(k)]) return false;
    }
    // Pass 2: S -= W V^-1 W^T and rhs -= W V^-1 (-g_p) over job k's points, job 0 into the system itself, job
    // k > 0 into its own lower triangle and right-hand side, added after in job order.
    const std::size_t area = stride * stride;
    runJobs([&](int k) {
      S* Ak = k == 0 ? A : job_reduced_.data() + (index(k) - 1) * area;
      S* rk = k == 0 ? rhs_.data() : job_rhs_.data() + (index(k) - 1) * stride;
      if (k > 0) {
        for (int i = 0; i < n; ++i) {
          rk[i] = S(0);
          for (int j = 0; j <= i; ++j) Ak[static_cast<std::size_t>(i) * stride + static_cast<std::size_t>(j)] = S(0);
        }
      }
      const auto [first, last] = jobPoints(k);
      for (std::size_t p = first; p < last; ++p) {
        if (!point_var_[p]) continue;
        const int begin = point_obs_begin_[p];
        const int end = point_obs_begin_[p + 1];
        for (int i = begin; i < end; ++i) {
          const std::size_t oi = index(point_obs_[index(i)]);
          const int a = camera_var_[index(observations_[oi].camera)];
          if (a < 0) continue;
          const Mat63 Y = W_[oi] * Vinv_[p];
          Eigen::Map<V6>(rk + 6 * a).noalias() -= W_[oi] * dp_[p];
          for (int j = begin; j < end; ++j) {
            const std::size_t oj = index(point_obs_[index(j)]);
            const int b = camera_var_[index(observations_[oj].camera)];
            if (b < 0 || b > a) continue;  // the lower triangle of blocks is all Cholesky reads
            subtractOuter(Y, W_[oj], Ak + static_cast<std::size_t>(6 * a) * stride + static_cast<std::size_t>(6 * b),
                          stride);
          }
        }
      }
    });
    for (int k = 1; k < capacity_.jobs; ++k) {
      const S* Ak = job_reduced_.data() + (index(k) - 1) * area;
      const S* rk = job_rhs_.data() + (index(k) - 1) * stride;
      for (int i = 0; i < n; ++i) {
        rhs_[index(i)] += rk[i];
        for (int j = 0; j <= i; ++j) {
          A[static_cast<std::size_t>(i) * stride + static_cast<std::size_t>(j)] +=
              Ak[static_cast<std::size_t>(i) * stride + static_cast<std::size_t>(j)];
        }
      }
    }
    for (int i = 0; i < n; ++i) dc_[index(i)] = rhs_[index(i)];
    if (n > 0) {
      if (!choleskyFactor<S>(A, n, stride)) return false;
      choleskySolve<S>(A, n, stride, dc_.data());
    }
    // Pass 3: the points' step.
    runJobs([&](int k) {
      const auto [first, last] = jobPoints(k);
      for (std::size_t p = first; p < last; ++p) {
        if (!point_var_[p]) {
          dp_[p].setZero();
          continue;
        }
        V3 r = -gp_[p];
        for (int i = point_obs_begin_[p]; i < point_obs_begin_[p + 1]; ++i) {
          const std::size_t oi = index(point_obs_[index(i)]);
          const int a = camera_var_[index(observations_[oi].camera)];
          if (a >= 0) r.noalias() -= W_[oi].transpose() * Eigen::Map<const V6>(dc_.data() + 6 * a);
        }
        dp_[p] = Vinv_[p] * r;
      }
    });
    return true;
  }

  // Decrease of the quadratic model, L(0) - L(dx) = 1/2 dx^T (lambda D dx - g), from (H + lambda D) dx = -g.
  S predictedDecrease(S lambda, const BaOptions<S>& options) const {
    S sum = S(0);
    for (int v = 0; v < num_variable_cameras_; ++v) {
      const Eigen::Map<const V6> d(dc_.data() + 6 * v);
      for (int k = 0; k < 6; ++k) {
        sum += d(k) * (lambda * damp(U_[index(v)](k, k), options) * d(k) - gc_[index(v)](k));
      }
    }
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (!point_var_[p]) continue;
      for (int k = 0; k < 3; ++k) sum += dp_[p](k) * (lambda * damp(V_[p](k, k), options) * dp_[p](k) - gp_[p](k));
    }
    return S(0.5) * sum;
  }

  S stepNorm() const {
    S sum = S(0);
    for (int i = 0; i < 6 * num_variable_cameras_; ++i) sum += dc_[index(i)] * dc_[index(i)];
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (point_var_[p]) sum += dp_[p].squaredNorm();
    }
    return std::sqrt(sum);
  }

  S parameterNorm() const {
    S sum = S(0);
    for (std::size_t c = 0; c < cameras_.size(); ++c) {
      if (camera_var_[c] >= 0) sum += cameras_[c].T_camera_world.t.squaredNorm();
    }
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (point_var_[p]) sum += points_[p].p_world.squaredNorm();
    }
    return std::sqrt(sum);
  }

  void applyStep() {
    for (std::size_t c = 0; c < cameras_.size(); ++c) {
      const int v = camera_var_[c];
      if (v < 0) continue;
      pose_backup_[c] = cameras_[c].T_camera_world;
      applyLeftIncrement<S>(cameras_[c].T_camera_world, V6(Eigen::Map<const V6>(dc_.data() + 6 * v)));
    }
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (!point_var_[p]) continue;
      point_backup_[p] = points_[p].p_world;
      points_[p].p_world += dp_[p];
    }
  }

  void restoreStep() {
    for (std::size_t c = 0; c < cameras_.size(); ++c) {
      if (camera_var_[c] >= 0) cameras_[c].T_camera_world = pose_backup_[c];
    }
    for (std::size_t p = 0; p < points_.size(); ++p) {
      if (point_var_[p]) points_[p].p_world = point_backup_[p];
    }
  }

  BundleAdjusterCapacity capacity_{};
  FixedVector<CameraSlot> cameras_;
  FixedVector<PointSlot> points_;
  FixedVector<ObservationSlot> observations_;
  // Workspace, filled to capacity at create() and indexed directly.
  FixedVector<int> camera_var_;            // variable index of each camera, -1 when fixed
  FixedVector<Pose> pose_backup_;          // poses before a trial step
  FixedVector<Mat66> U_;                   // per variable camera: sum w Jc^T Jc
  FixedVector<V6> gc_;                     // per variable camera: sum w Jc^T r
  FixedVector<Mat66> job_U_;               // jobs 1.. : their own U per variable camera, (jobs - 1) x cameras
  FixedVector<V6> job_gc_;                 // and g_c
  FixedVector<S> job_reduced_;             // and their share of the reduced system, (jobs - 1) x (6 cameras)^2
  FixedVector<S> job_rhs_;                 // and of its right-hand side
  std::array<int, kMaxJobs + 1> job_point_begin_{};  // job k's points: [begin[k], begin[k + 1])
  BaRunJobs run_jobs_ = nullptr;                     // the current solve's runner
  FixedVector<Mat33> V_;                   // per point: sum w Jp^T Jp
  FixedVector<Mat33> Vinv_;                // per point: (V + lambda D)^-1
  FixedVector<V3> gp_;                     // per point: sum w Jp^T r
  FixedVector<V3> dp_;                     // per point: the step
  FixedVector<V3> point_backup_;           // points before a trial step
  FixedVector<std::uint8_t> point_var_;    // 1 when the point moves
  FixedVector<int> point_obs_begin_;       // CSR offsets of each point's used observations (points + 1)
  FixedVector<int> point_obs_;             // observation indices grouped by point
  FixedVector<std::uint8_t> obs_used_;     // 1 when the observation is in this solve's cost
  FixedVector<Mat63> W_;                   // per observation: w Jc^T Jp
  FixedVector<S> reduced_;                 // the reduced camera system, row-major, lower triangle used
  FixedVector<S> rhs_;                     // its right-hand side
  FixedVector<S> dc_;                      // the camera step
  int num_variable_cameras_ = 0;
};

}  // namespace fovea::sfm
