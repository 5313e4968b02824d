// The similarity that puts a monocular map into the field frame: camera poses the SfM map gives (T_map_camera)
// paired with camera poses the AprilTags give for the same capture (T_field_camera), fitted robustly so one bad
// lone-tag solve cannot bend the map. A fixed ring of the newest pairs (the map's scale drifts slowly, so old
// pairs age out), taken once at start-up; add() and fit() allocate nothing.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/evaluation.hpp"

namespace fovea::sfm::stream {

/// When a fit counts as metric, and how it is found. The gates are wide because a lone tag a few metres away
/// gives camera centres off by decimetres (the simulator's drive-by: 0.05-0.7 m, one 1.4 m flip); the fit's own
/// error shrinks with the number of pairs, which the scale-error rule accounts for.
struct FieldFitOptions {
  int max_pairs = 64;               ///< ring of the newest pairs
  int min_inliers = 10;             ///< fewer inlier pairs: arbitrary
  double min_inlier_fraction = 0.5; ///< of the pairs in the ring
  double inlier_m = 0.5;            ///< a pair is an inlier when its camera centre lands within this ...
  double inlier_deg = 10.0;         ///< ... and its rotation within this
  double max_residual_m = 0.35;     ///< RMS centre residual of the inliers must be under this ...
  double max_residual_deg = 6.0;    ///< ... and the RMS rotation residual under this
  double min_spread_m = 0.3;        ///< inlier field centres' RMS distance from their centroid (a baseline) ...
  /// ... and the expected relative scale error, residual_m / sqrt(inliers) / spread_m, under this.
  double max_scale_error = 0.1;
  double rotation_weight = 1.0;     ///< weight of the rotations against the normalised centres in the fit
  int hypotheses = 96;              ///< two-pair hypotheses tried (all pairs of pairs when fewer)
};

/// One fit's outcome. `metric` only when every rule of FieldFitOptions holds; the numbers are reported either way
/// (from the best hypothesis) so a result can say why the map is still arbitrary.
struct FieldFit {
  bool metric = false;
  Sim3 map_to_field;   ///< p_field = scale * R * p_map + t
  int pairs = 0;       ///< in the ring
  int inliers = 0;
  double residual_m = 0;    ///< RMS centre residual of the inliers (field metres)
  double residual_deg = 0;  ///< RMS rotation residual of the inliers
  double spread_m = 0;      ///< RMS distance of the inlier field centres from their centroid
  double scale_error = 0;   ///< expected relative scale error: residual_m / sqrt(inliers) / spread_m

  /// T_field_camera of a map pose under this fit.
  [[nodiscard]] geo::Pose3d apply(const geo::Pose3d& T_map_camera) const {
    return geo::Pose3d(map_to_field.R * T_map_camera.R, map_to_field * T_map_camera.t);
  }
};

/// The least-squares similarity over the pairs with use[i] != 0: the rotation maximises
/// tr(R^T M) with M = (1/n) sum (y_i - y_mean)/sigma_y (x_i - x_mean)^T/sigma_x + w (1/n) sum R_field_i R_map_i^T
/// (Umeyama's centre covariance, made scale-free, plus the rotations, so collinear centres - a straight drive -
/// still fix the rotation about the line), then scale and translation by least squares on the centres given R.
/// False when fewer than 2 pairs are used or their map centres coincide.
inline bool fitSimilarity(const std::vector<geo::Pose3d>& map, const std::vector<geo::Pose3d>& field,
                          const std::vector<std::uint8_t>& use, int count, double rotation_weight, Sim3& out) {
  Eigen::Vector3d mx = Eigen::Vector3d::Zero(), my = Eigen::Vector3d::Zero();
  int n = 0;
  for (int i = 0; i < count; ++i) {
    if (use[static_cast<std::size_t>(i)] == 0) continue;
    mx += map[static_cast<std::size_t>(i)].t;
    my += field[static_cast<std::size_t>(i)].t;
    ++n;
  }
  if (n < 2) return false;
  mx /= n;
  my /= n;
  double vx = 0, vy = 0;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero(), rot = Eigen::Matrix3d::Zero();
  for (int i = 0; i < count; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (use[k] == 0) continue;
    const Eigen::Vector3d dx = map[k].t - mx, dy = field[k].t - my;
    vx += dx.squaredNorm();
    vy += dy.squaredNorm();
    cov.noalias() += dy * dx.transpose();
    rot.noalias() += field[k].R * map[k].R.transpose();
  }
  if (!(vx > 1e-18) || !(vy > 1e-18)) return false;
  const Eigen::Matrix3d M = cov / std::sqrt(vx * vy) + rotation_weight * rot / n;
  out.R = nearestRotation(M);
  const double s = (cov.transpose() * out.R).trace() / vx;  // sum dy . R dx / sum |dx|^2
  if (!(s > 0)) return false;
  out.scale = s;
  out.t = my - s * (out.R * mx);
  return true;
}

class FieldFitter {
 public:
  FieldFitter() = default;

  /// Takes the ring (options.max_pairs). kInvalidConfig for a ring under 3 or rules out of range.
  [[nodiscard]] static Expected<FieldFitter> create(const FieldFitOptions& options) {
    if (options.max_pairs < 3 || options.max_pairs > 100000 || options.min_inliers < 3 ||
        options.min_inliers > options.max_pairs || !(options.inlier_m > 0) || !(options.inlier_deg > 0) ||
        !(options.min_inlier_fraction >= 0 && options.min_inlier_fraction <= 1) || options.hypotheses < 1 ||
        !(options.rotation_weight >= 0)) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "field fit options out of range",
                                       "max_pairs %d, min_inliers %d", options.max_pairs, options.min_inliers));
    }
    FieldFitter f;
    f.options_ = options;
    const auto n = static_cast<std::size_t>(options.max_pairs);
    f.map_.assign(n, geo::Pose3d());
    f.field_.assign(n, geo::Pose3d());
    f.use_.assign(n, 0);
    f.best_use_.assign(n, 0);
    return f;
  }

  [[nodiscard]] const FieldFitOptions& options() const { return options_; }
  [[nodiscard]] int pairs() const { return count_; }
  [[nodiscard]] std::size_t arenaBytes() const {
    return (map_.size() + field_.size()) * sizeof(geo::Pose3d) + use_.size() + best_use_.size();
  }

  /// Forgets every pair (a new map: its frame and scale are unrelated to the old one's).
  void clear() {
    count_ = 0;
    next_ = 0;
  }

  /// Adds a pair, replacing the oldest when the ring is full.
  void add(const geo::Pose3d& T_map_camera, const geo::Pose3d& T_field_camera) {
    const auto k = static_cast<std::size_t>(next_);
    map_[k] = T_map_camera;
    field_[k] = T_field_camera;
    next_ = (next_ + 1) % options_.max_pairs;
    count_ = std::min(count_ + 1, options_.max_pairs);
  }

  /// Fits over the ring: two-pair hypotheses (deterministic, spread over the ring), the one with the most
  /// inliers (ties: the smaller residual) refitted on its inliers twice, then the metric rules.
  [[nodiscard]] FieldFit fit() {
    FieldFit best;
    best.pairs = count_;
    if (count_ < 2) return best;
    const int n = count_;
    const int all = n * (n - 1) / 2;
    const int tries = std::min(all, options_.hypotheses);
    double best_cost = 1e300;
    int best_inliers = -1;
    std::uint32_t state = 0x9e3779b9u;
    for (int h = 0; h < tries; ++h) {
      int a = 0, b = 0;
      if (all <= options_.hypotheses) {
        pairIndex(h, n, a, b);
      } else {
        state = state * 1664525u + 1013904223u;
        a = static_cast<int>((state >> 8) % static_cast<std::uint32_t>(n));
        state = state * 1664525u + 1013904223u;
        b = static_cast<int>((state >> 8) % static_cast<std::uint32_t>(n - 1));
        if (b >= a) ++b;
      }
      std::fill(use_.begin(), use_.begin() + n, std::uint8_t{0});
      use_[static_cast<std::size_t>(a)] = use_[static_cast<std::size_t>(b)] = 1;
      Sim3 s;
      if (!fitSimilarity(map_, field_, use_, n, options_.rotation_weight, s)) continue;
      double cost = 0;
      const int inliers = classify(s, use_, cost);
      if (inliers > best_inliers || (inliers == best_inliers && cost < best_cost)) {
        best_inliers = inliers;
        best_cost = cost;
        std::copy(use_.begin(), use_.begin() + n, best_use_.begin());
        best.map_to_field = s;
      }
    }
    if (best_inliers < 2) return best;
    for (int round = 0; round < 2; ++round) {
      Sim3 s;
      if (!fitSimilarity(map_, field_, best_use_, n, options_.rotation_weight, s)) break;
      double cost = 0;
      std::copy(best_use_.begin(), best_use_.begin() + n, use_.begin());
      if (classify(s, use_, cost) < 2) break;
      best.map_to_field = s;
      std::copy(use_.begin(), use_.begin() + n, best_use_.begin());
    }
    measure(best);
    const FieldFitOptions& o = options_;
    best.metric = best.inliers >= o.min_inliers && best.inliers >= o.min_inlier_fraction * n &&
                  best.residual_m <= o.max_residual_m && best.residual_deg <= o.max_residual_deg &&
                  best.spread_m >= o.min_spread_m && best.scale_error <= o.max_scale_error;
    return best;
  }

 private:
  // The h-th (a, b) with a < b, row by row.
  static void pairIndex(int h, int n, int& a, int& b) {
    a = 0;
    int row = n - 1;
    while (h >= row) {
      h -= row;
      ++a;
      --row;
    }
    b = a + 1 + h;
  }

  static double rotationDeg(const Eigen::Matrix3d& R) {
    return geo::rotationAngleRad<double>(R) * 180.0 / 3.14159265358979323846;
  }

  // Marks the inliers of `s` in `use` (every pair tested) and sums their truncated squared residuals.
  int classify(const Sim3& s, std::vector<std::uint8_t>& use, double& cost) const {
    int inliers = 0;
    cost = 0;
    for (int i = 0; i < count_; ++i) {
      const auto k = static_cast<std::size_t>(i);
      const double e_m = (s * map_[k].t - field_[k].t).norm();
      const double e_deg = rotationDeg(field_[k].R.transpose() * s.R * map_[k].R);
      const bool in = e_m <= options_.inlier_m && e_deg <= options_.inlier_deg;
      use[k] = in ? 1 : 0;
      inliers += in ? 1 : 0;
      const double r = std::min(e_m / options_.inlier_m, 1.0);
      cost += r * r;
    }
    return inliers;
  }

  void measure(FieldFit& f) const {
    double sm = 0, sd = 0;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int n = 0;
    for (int i = 0; i < count_; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (best_use_[k] == 0) continue;
      sm += (f.map_to_field * map_[k].t - field_[k].t).squaredNorm();
      const double e = rotationDeg(field_[k].R.transpose() * f.map_to_field.R * map_[k].R);
      sd += e * e;
      centroid += field_[k].t;
      ++n;
    }
    f.inliers = n;
    if (n == 0) return;
    centroid /= n;
    double spread = 0;
    for (int i = 0; i < count_; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (best_use_[k] != 0) spread += (field_[k].t - centroid).squaredNorm();
    }
    f.residual_m = std::sqrt(sm / n);
    f.residual_deg = std::sqrt(sd / n);
    f.spread_m = std::sqrt(spread / n);
    f.scale_error = f.spread_m > 0 ? f.residual_m / std::sqrt(static_cast<double>(n)) / f.spread_m : 1e300;
  }

  FieldFitOptions options_;
  std::vector<geo::Pose3d> map_, field_;
  std::vector<std::uint8_t> use_, best_use_;
  int count_ = 0, next_ = 0;
};

}  // namespace fovea::sfm::stream
