// Incremental structure from motion over a set of images (the host's offline mode, `fovea sfm`): pairwise
// geometric verification, tracks from the verified matches, the best initial pair, next-best-view registration
// by PnP, triangulation of new tracks, local bundle adjustment after each registration and global bundle
// adjustment as the model grows and at the end (the scheme of COLMAP: Schoenberger & Frahm, "Structure-from-
// Motion Revisited", CVPR 2016; the implementation is fovea's own).
//
// Host-side: the whole problem lives in memory, sized once at the start of reconstruct() from the input (the
// coprocessor's streaming mapper keeps a bounded window instead). No I/O; errors as values.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/bundle_adjuster.hpp"
#include "fovea/algo/sfm/pnp.hpp"
#include "fovea/algo/sfm/reprojection.hpp"
#include "fovea/algo/sfm/triangulation.hpp"
#include "fovea/algo/sfm/two_view.hpp"

namespace fovea::sfm {

/// A putative match between feature `a` of the pair's first image and feature `b` of its second.
struct FeatureMatch {
  int a = 0;
  int b = 0;
};

/// The matches of one candidate pair of images (i < j or not; any order).
struct ImagePair {
  int i = 0;
  int j = 0;
  std::vector<FeatureMatch> matches;
};

/// Everything the mapper reads: per image its undistorted keypoints (pixels of the ideal pinhole K), and the
/// putative matches of the candidate pairs. One camera for all images.
struct MapperInput {
  Pinhole<double> K;
  int width_px = 0, height_px = 0;               ///< for the spread score of next-best-view
  std::vector<std::vector<Eigen::Vector2d>> keypoints_px;  ///< [image][feature]
  std::vector<ImagePair> pairs;
};

struct MapperOptions {
  double verify_threshold_px = 2.0;   ///< Sampson threshold of the pairwise essential matrix
  int min_verified_matches = 25;      ///< a pair with fewer essential inliers is dropped
  /// Iterations of the verification's first pass. Most pairs either overlap well, and their model is
  /// found within these, or not at all (a handful of chance inliers); a pair whose first pass ends with at least
  /// verify_retry_min_inliers but under min_verified_matches is run again with verify_retry_iterations (1000:
  /// OpenCV's method overload, which ignores its bound, behaves like that). Measured in docs/SFM.md,
  /// "Verification in two passes". With the five-point estimator "again" continues the first pass's search
  /// (RelativePoseEstimator: the answer of a fresh 1000-sample search, for 700 more samples).
  int verify_iterations = 300;
  int verify_retry_iterations = 1000;
  int verify_retry_min_inliers = 15;
  /// A probe before the first pass, for pairs with fewer than verify_probe_max_matches matches (where the pairs
  /// that do not overlap are: 50-110 chance matches on the synthetic sets): verify_probe_iterations samples,
  /// and a pair whose best model has fewer than verify_probe_min_inliers inliers is dropped there. A pair the
  /// probe keeps is verified as without it (the five-point search goes on from the probe's samples to the answer
  /// a fresh search gives; MAGSAC++ starts again from the same seed), so the probe changes only
  /// which pairs are dropped early, and the models not at all where it drops none of the pairs the first pass
  /// would have kept (docs/SFM.md, "Session 17"). 0 iterations: no probe.
  int verify_probe_iterations = 100;
  int verify_probe_min_inliers = 12;
  int verify_probe_max_matches = 200;
  /// The pairs' estimator: kFivePoint (estimateRelativePose: fovea's five-point LO-MSAC, which also gives each
  /// pair's pose; no allocation, the same answer with any OpenCV) or kMagsac (OpenCV's USAC MAGSAC++, the default
  /// until session 21). Compared in docs/SFM.md, "Session 21".
  EssentialMethod verify_method = EssentialMethod::kFivePoint;
  double min_init_angle_rad = 3.0 * 3.14159265358979323846 / 180;  ///< median parallax of the initial pair
  int init_candidates = 12;           ///< pairs (most inliers first) tried as the initial pair
  int min_init_points = 15;           ///< points the initial pair must triangulate
  PnpOptions pnp{3.0, 0.9999, 1000, 20, 20, RobustLoss<double>{LossKind::kHuber, 1.0}};
  double min_pnp_inlier_ratio = 0.2;  ///< of the 2D-3D matches; below is "not registered"
  int max_registration_attempts = 3;  ///< per image
  TriangulationGates<double> gates{1.5 * 3.14159265358979323846 / 180, 4.0};
  double max_reprojection_px = 4.0;   ///< observations beyond this after a bundle adjustment are dropped
  int local_window = 6;               ///< variable images of the local bundle adjustment (COLMAP: 6)
  int local_iterations = 25;
  int global_iterations = 100;
  double global_growth = 1.25;        ///< global BA when the model has grown by this factor since the last one
  /// Where the adjustments before the last two stop (relative cost decrease of a step; the last two use
  /// BaOptions' 1e-6). The model is adjusted again after each, so 1e-5 loses nothing measured and takes
  /// 7-22 % off the mapping (docs/SFM.md, "Session 22").
  double interim_function_tolerance = 1e-5;
  RobustLoss<double> loss{LossKind::kHuber, 1.0};
  /// Parts each bundle adjustment's work is cut into, run over OpenCV's workers (BundleAdjusterCapacity::jobs):
  /// the model depends on this, not on the thread count. Each part past the first holds a copy of the reduced
  /// camera system ((6 x images)^2 doubles: 0.45 MB at 40 images); 2, the cores it was measured on.
  int ba_jobs = 2;
  /// Progress messages (registration attempts, bundle adjustments) for --verbose; empty: silent.
  std::function<void(const char*)> log;
  /// How far the reconstruction is, for a progress line: ("verifying pairs", done, pairs) before and after the
  /// verification, ("registering", registered, images) after the initial pair and each registration, ("final
  /// adjustments", k, 2) as the last two start. On the calling thread; empty: nothing.
  std::function<void(const char* stage, int done, int total)> progress;
};

/// One element of a track: feature `feature` of image `image`, and whether it currently supports the track's
/// point (registered image, within max_reprojection_px).
struct TrackElement {
  int image = 0;
  int feature = 0;
  std::uint8_t inlier = 0;
};

/// The reconstruction: poses of the registered images and the tracks with their points.
struct Reconstruction {
  std::vector<std::uint8_t> registered;        ///< per image
  std::vector<geo::Pose3d> T_camera_world;     ///< per image (identity when not registered)
  std::vector<int> track_begin;                ///< CSR: elements of track t are [track_begin[t], track_begin[t+1])
  std::vector<TrackElement> elements;
  std::vector<Eigen::Vector3d> points;         ///< per track
  std::vector<std::uint8_t> has_point;         ///< per track
  std::vector<int> feature_track;              ///< per (image, feature) node: its track or -1
  std::vector<int> node_offset;                ///< node of (image, feature) = node_offset[image] + feature
  int init_a = -1, init_b = -1;
  int verified_pairs = 0;
  struct PairStat {
    int i, j, matches, inliers;
  };
  std::vector<PairStat> pair_stats;  ///< per candidate pair: putative matches and essential-matrix inliers

  [[nodiscard]] int imageCount() const { return static_cast<int>(registered.size()); }
  [[nodiscard]] int trackCount() const { return static_cast<int>(points.size()); }
  [[nodiscard]] int registeredCount() const {
    return static_cast<int>(std::count(registered.begin(), registered.end(), std::uint8_t{1}));
  }
  [[nodiscard]] int pointCount() const {
    return static_cast<int>(std::count(has_point.begin(), has_point.end(), std::uint8_t{1}));
  }
  /// Inlier observations of track t.
  [[nodiscard]] int trackLength(int t) const {
    int n = 0;
    for (int e = track_begin[static_cast<std::size_t>(t)]; e < track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
      n += elements[static_cast<std::size_t>(e)].inlier;
    }
    return n;
  }
};

/// Summary statistics of a reconstruction (the numbers `fovea sfm` prints).
struct ReconstructionStats {
  int images = 0, registered = 0, points = 0, observations = 0;
  double mean_track_length = 0;
  double observations_per_image = 0;
  double rmse_px = 0;
};

[[nodiscard]] inline ReconstructionStats reconstructionStats(const Reconstruction& r, const MapperInput& in) {
  ReconstructionStats s;
  s.images = r.imageCount();
  s.registered = r.registeredCount();
  double sq = 0;
  for (int t = 0; t < r.trackCount(); ++t) {
    if (!r.has_point[static_cast<std::size_t>(t)]) continue;
    ++s.points;
    for (int e = r.track_begin[static_cast<std::size_t>(t)]; e < r.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
      const TrackElement& el = r.elements[static_cast<std::size_t>(e)];
      if (!el.inlier) continue;
      ++s.observations;
      const Eigen::Vector2d res = reprojectionResidual<double>(
          in.K, r.T_camera_world[static_cast<std::size_t>(el.image)], r.points[static_cast<std::size_t>(t)],
          in.keypoints_px[static_cast<std::size_t>(el.image)][static_cast<std::size_t>(el.feature)]);
      sq += res.squaredNorm();
    }
  }
  if (s.points > 0) s.mean_track_length = static_cast<double>(s.observations) / s.points;
  if (s.registered > 0) s.observations_per_image = static_cast<double>(s.observations) / s.registered;
  if (s.observations > 0) s.rmse_px = std::sqrt(sq / s.observations);
  return s;
}

namespace detail {

inline int findRoot(std::vector<int>& parent, int x) {
  while (parent[static_cast<std::size_t>(x)] != x) {
    parent[static_cast<std::size_t>(x)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    x = parent[static_cast<std::size_t>(x)];
  }
  return x;
}

}  // namespace detail

/// The incremental mapper. Usage: `IncrementalMapper m(input, options); auto r = m.reconstruct();`.
class IncrementalMapper {
 public:
  IncrementalMapper(const MapperInput& input, const MapperOptions& options) : in_(input), opt_(options) {}

  /// Runs the whole reconstruction. Errors: kInvalidArgument (no images, a match outside its image's features,
  /// a pair naming an unknown image); kDegenerate with a message saying why when no model can start (a single
  /// image, no pair survives geometric verification: no overlap, or no pair has parallax: identical images or
  /// pure rotation). Images that cannot be registered stay unregistered (Reconstruction::registered).
  [[nodiscard]] Expected<Reconstruction> reconstruct() {
    const int n_images = static_cast<int>(in_.keypoints_px.size());
    if (n_images == 0) return fail(Errc::kInvalidArgument, "no images");
    if (opt_.verify_method != EssentialMethod::kMagsac && opt_.verify_method != EssentialMethod::kFivePoint) {
      return fail(Errc::kInvalidArgument, "pair verification runs MAGSAC++ or the five-point MSAC only");
    }
    if (opt_.ba_jobs < 1 || opt_.ba_jobs > BundleAdjuster<double>::kMaxJobs) {
      return std::unexpected(makeError(Errc::kInvalidArgument, "bundle adjustment jobs out of range", "%d (1 to %d)",
                                       opt_.ba_jobs, BundleAdjuster<double>::kMaxJobs));
    }
    if (!(opt_.interim_function_tolerance >= 0.0) || !std::isfinite(opt_.interim_function_tolerance)) {
      return fail(Errc::kInvalidArgument, "the interim adjustments' function tolerance must be finite and >= 0");
    }
    if (n_images < 2) return fail(Errc::kDegenerate, "one image: structure from motion needs two or more views");
    if (n_images > BundleAdjuster<double>::kMaxCamerasLimit) {
      return std::unexpected(makeError(Errc::kCapacity, "too many images for the bundle adjuster", "%d > %d",
                                       n_images, BundleAdjuster<double>::kMaxCamerasLimit));
    }
    r_ = Reconstruction{};
    r_.registered.assign(static_cast<std::size_t>(n_images), 0);
    r_.T_camera_world.assign(static_cast<std::size_t>(n_images), geo::Pose3d());
    attempts_.assign(static_cast<std::size_t>(n_images), 0);
    const int n_pairs = static_cast<int>(in_.pairs.size());
    report("verifying pairs", 0, n_pairs);
    if (auto v = verifyPairs(); !v) return std::unexpected(v.error());
    report("verifying pairs", n_pairs, n_pairs);
    if (verified_.empty()) {
      return fail(Errc::kDegenerate,
                  "no image pair survives geometric verification (no overlap between the images, or too little "
                  "texture)");
    }
    buildTracks();
    if (auto init = initialize(); !init) return std::unexpected(init.error());
    globalBundleAdjust(opt_.interim_function_tolerance);
    report("registering", r_.registeredCount(), n_images);
    int last_global = 2;
    // Next-best-view: register the image that sees the most (and best spread) triangulated points; retry
    // images that failed once the map has grown.
    for (;;) {
      int next = nextBestView();
      if (next < 0) {
        // Too few 2D-3D matches anywhere: a chain of images (a ring, an orbit) may still continue from the
        // relative pose of a verified pair, scaled by the points both images see.
        next = registerFromPair();
        if (next < 0) break;
      } else if (!registerImage(next)) {
        continue;
      }
      triangulateImage(next);
      const int reg = r_.registeredCount();
      report("registering", reg, n_images);
      if (reg >= static_cast<int>(opt_.global_growth * last_global)) {
        globalBundleAdjust(opt_.interim_function_tolerance);
        retriangulateAll();
        last_global = reg;
      } else {
        localBundleAdjust(next);
      }
    }
    // The model's last two adjustments run to the solver's own tolerance.
    report("final adjustments", 0, 2);
    globalBundleAdjust(BaOptions<double>{}.function_tolerance);
    retriangulateAll();
    report("final adjustments", 1, 2);
    globalBundleAdjust(BaOptions<double>{}.function_tolerance);
    report("final adjustments", 2, 2);
    return std::move(r_);
  }

 private:
  void report(const char* stage, int done, int total) const {
    if (opt_.progress) opt_.progress(stage, done, total);
  }

  struct Verified {
    int i, j;
    std::vector<FeatureMatch> inliers;
    cv::Matx33d E;      ///< the essential matrix the inliers fit
    geo::Pose3d T_j_i;  ///< relative pose from E, unit baseline: relativePose() computes it on first use
    bool pose_tried = false, has_pose = false;
  };

  [[nodiscard]] const Eigen::Vector2d& kp(int image, int feature) const {
    return in_.keypoints_px[static_cast<std::size_t>(image)][static_cast<std::size_t>(feature)];
  }

  // One verification pass over a pair's matched pixels p1 <-> p2: the essential matrix, the inlier flags (the
  // matches within verify_threshold_px of E, as MAGSAC++'s mask: no cheirality) and, for the five-point
  // estimator, the relative pose. Returns the inliers; 0 without a model.
  struct PairModel {
    cv::Matx33d E;
    std::optional<geo::Pose3d> T_j_i;
  };

  // The five-point search of one pair, on its matches' rays (x = K^-1 (u, v, 1), normalised once): each pass
  // continues the one before (RelativePoseEstimator), so the probe's and the first pass's samples are not drawn
  // again by the passes after them; each pass's answer is the one a fresh search of its length would give.
  RelativePoseOptions fivePointOptions(const ImagePair& pair) const {
    RelativePoseOptions ro;
    ro.threshold_px = opt_.verify_threshold_px;
    ro.confidence = 0.9999;
    ro.seed = 0x5EED ^ (static_cast<std::uint64_t>(pair.i) << 32) ^ static_cast<std::uint64_t>(pair.j);
    ro.flag_in_front = false;
    return ro;
  }

  int fivePointPass(RelativePoseEstimator& estimator, int iterations, PairModel& model) const {
    model.T_j_i.reset();
    const auto rp = estimator.run(iterations);
    if (!rp) return 0;
    const Eigen::Matrix3d E = hat<double>(rp->T_2_1.t) * rp->T_2_1.R;
    model.E = cv::Matx33d(E(0, 0), E(0, 1), E(0, 2), E(1, 0), E(1, 1), E(1, 2), E(2, 0), E(2, 1), E(2, 2));
    // As recoverPose's bar in relativePose(): half of min_verified_matches in front of both cameras.
    if (rp->pose_inliers >= opt_.min_verified_matches / 2) model.T_j_i = rp->T_2_1;
    return rp->essential_inliers;
  }

  int magsacPass(std::vector<Eigen::Vector2d>& p1, std::vector<Eigen::Vector2d>& p2, int iterations,
                 std::vector<std::uint8_t>& flags, PairModel& model) const {
    const int n = static_cast<int>(p1.size());
    model.T_j_i.reset();
    flags.assign(p1.size(), 0);
    const cv::Mat m1(n, 1, CV_64FC2, p1.data()), m2(n, 1, CV_64FC2, p2.data());
    cv::Mat mask;
    const cv::Mat E = magsacEssential(m1, m2, in_.K, opt_.verify_threshold_px, iterations, mask);
    if (E.rows != 3 || E.cols != 3 || mask.empty()) return 0;
    model.E = cv::Matx33d(E);
    int count = 0;
    for (int q = 0; q < n; ++q) {
      flags[static_cast<std::size_t>(q)] = mask.at<std::uint8_t>(q) != 0;
      count += flags[static_cast<std::size_t>(q)];
    }
    return count;
  }

  Status verifyPairs() {
    const int n_images = r_.imageCount();
    for (const ImagePair& pair : in_.pairs) {
      if (pair.i < 0 || pair.i >= n_images || pair.j < 0 || pair.j >= n_images || pair.i == pair.j) {
        return std::unexpected(makeError(Errc::kInvalidArgument, "image pair names an unknown image", "%d-%d",
                                         pair.i, pair.j));
      }
      const auto ni = static_cast<int>(in_.keypoints_px[static_cast<std::size_t>(pair.i)].size());
      const auto nj = static_cast<int>(in_.keypoints_px[static_cast<std::size_t>(pair.j)].size());
      for (const FeatureMatch& m : pair.matches) {
        if (m.a < 0 || m.a >= ni || m.b < 0 || m.b >= nj) {
          return std::unexpected(makeError(Errc::kInvalidArgument, "match outside the image's features",
                                           "pair %d-%d", pair.i, pair.j));
        }
      }
    }
    // Pairs are independent (each RANSAC seeds its own generator): verified in parallel over OpenCV's workers,
    // kept in input order, so the result is the same with any thread count.
    struct Outcome {
      bool tried = false, kept = false;
      Reconstruction::PairStat stats{};
      Verified v{0, 0, {}, cv::Matx33d(), geo::Pose3d(), false, false};
    };
    std::vector<Outcome> outcomes(in_.pairs.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(in_.pairs.size())), [&](const cv::Range& range) {
      std::vector<Eigen::Vector2d> p1, p2;
      std::vector<Eigen::Vector3d> x1, x2;
      std::vector<std::uint8_t> flags;
      const bool five_point = opt_.verify_method == EssentialMethod::kFivePoint;
      for (int k = range.start; k < range.end; ++k) {
        const ImagePair& pair = in_.pairs[static_cast<std::size_t>(k)];
        Outcome& out = outcomes[static_cast<std::size_t>(k)];
        if (static_cast<int>(pair.matches.size()) < opt_.min_verified_matches) continue;
        // Each estimator's input: the five-point search's rays, or MAGSAC++'s pixels.
        p1.clear();
        p2.clear();
        x1.clear();
        x2.clear();
        for (const FeatureMatch& m : pair.matches) {
          if (five_point) {
            x1.push_back(in_.K.normalised(kp(pair.i, m.a)));
            x2.push_back(in_.K.normalised(kp(pair.j, m.b)));
          } else {
            p1.push_back(kp(pair.i, m.a));
            p2.push_back(kp(pair.j, m.b));
          }
        }
        const int n = static_cast<int>(pair.matches.size());
        flags.assign(pair.matches.size(), 0);
        PairModel model;
        std::optional<RelativePoseEstimator> estimator;
        if (five_point) estimator.emplace(x1, x2, in_.K, fivePointOptions(pair), flags);
        auto estimate = [&](int iterations) {
          return five_point ? fivePointPass(*estimator, iterations, model)
                            : magsacPass(p1, p2, iterations, flags, model);
        };
        if (opt_.verify_probe_iterations > 0 && n < opt_.verify_probe_max_matches) {
          const int probe_inliers = estimate(opt_.verify_probe_iterations);
          if (probe_inliers < opt_.verify_probe_min_inliers) {
            out.tried = true;
            out.stats = {pair.i, pair.j, n, probe_inliers};
            continue;
          }
        }
        int inliers = estimate(opt_.verify_iterations);
        if (inliers < opt_.min_verified_matches && inliers >= opt_.verify_retry_min_inliers &&
            opt_.verify_retry_iterations > opt_.verify_iterations) {
          inliers = estimate(opt_.verify_retry_iterations);
        }
        if (inliers == 0) continue;
        // (posed: the five-point search gave the pair's pose, relativePose() has nothing to add)
        Verified v{
            pair.i, pair.j, {}, model.E, model.T_j_i.value_or(geo::Pose3d()), five_point, model.T_j_i.has_value()};
        for (int q = 0; q < n; ++q) {
          if (flags[static_cast<std::size_t>(q)]) v.inliers.push_back(pair.matches[static_cast<std::size_t>(q)]);
        }
        out.tried = true;
        out.stats = {pair.i, pair.j, n, inliers};
        if (inliers < opt_.min_verified_matches) continue;
        out.v = std::move(v);
        out.kept = true;
      }
    });
    for (Outcome& out : outcomes) {
      if (out.tried) r_.pair_stats.push_back(out.stats);
      if (out.kept) verified_.push_back(std::move(out.v));
    }
    r_.verified_pairs = static_cast<int>(verified_.size());
    return {};
  }

  // Tracks are the connected components of the verified matches over (image, feature) nodes. A component with
  // two features of one image is inconsistent: only its first feature in that image is kept.
  void buildTracks() {
    const int n_images = r_.imageCount();
    r_.node_offset.assign(static_cast<std::size_t>(n_images) + 1, 0);
    for (int i = 0; i < n_images; ++i) {
      r_.node_offset[static_cast<std::size_t>(i) + 1] =
          r_.node_offset[static_cast<std::size_t>(i)] + static_cast<int>(in_.keypoints_px[static_cast<std::size_t>(i)].size());
    }
    const int n_nodes = r_.node_offset.back();
    std::vector<int> parent(static_cast<std::size_t>(n_nodes));
    std::iota(parent.begin(), parent.end(), 0);
    std::vector<std::uint8_t> matched(static_cast<std::size_t>(n_nodes), 0);
    for (const Verified& v : verified_) {
      for (const FeatureMatch& m : v.inliers) {
        const int a = r_.node_offset[static_cast<std::size_t>(v.i)] + m.a;
        const int b = r_.node_offset[static_cast<std::size_t>(v.j)] + m.b;
        matched[static_cast<std::size_t>(a)] = matched[static_cast<std::size_t>(b)] = 1;
        const int ra = detail::findRoot(parent, a), rb = detail::findRoot(parent, b);
        if (ra != rb) parent[static_cast<std::size_t>(std::max(ra, rb))] = std::min(ra, rb);
      }
    }
    // Number the components of matched nodes, count their elements, then fill the CSR arrays.
    std::vector<int> root_track(static_cast<std::size_t>(n_nodes), -1);
    r_.feature_track.assign(static_cast<std::size_t>(n_nodes), -1);
    int tracks = 0;
    for (int node = 0; node < n_nodes; ++node) {
      if (!matched[static_cast<std::size_t>(node)]) continue;
      const int root = detail::findRoot(parent, node);
      if (root_track[static_cast<std::size_t>(root)] < 0) root_track[static_cast<std::size_t>(root)] = tracks++;
      r_.feature_track[static_cast<std::size_t>(node)] = root_track[static_cast<std::size_t>(root)];
    }
    // Drop second features of one image in a track (nodes are visited image by image, in order).
    std::vector<int> last_image(static_cast<std::size_t>(tracks), -1);
    std::vector<int> counts(static_cast<std::size_t>(tracks), 0);
    for (int i = 0; i < n_images; ++i) {
      for (int node = r_.node_offset[static_cast<std::size_t>(i)]; node < r_.node_offset[static_cast<std::size_t>(i) + 1]; ++node) {
        const int t = r_.feature_track[static_cast<std::size_t>(node)];
        if (t < 0) continue;
        if (last_image[static_cast<std::size_t>(t)] == i) {
          r_.feature_track[static_cast<std::size_t>(node)] = -1;
          continue;
        }
        last_image[static_cast<std::size_t>(t)] = i;
        ++counts[static_cast<std::size_t>(t)];
      }
    }
    r_.track_begin.assign(static_cast<std::size_t>(tracks) + 1, 0);
    for (int t = 0; t < tracks; ++t) {
      r_.track_begin[static_cast<std::size_t>(t) + 1] = r_.track_begin[static_cast<std::size_t>(t)] + counts[static_cast<std::size_t>(t)];
    }
    r_.elements.assign(static_cast<std::size_t>(r_.track_begin.back()), TrackElement{});
    std::vector<int> fill(r_.track_begin.begin(), r_.track_begin.end() - 1);
    for (int i = 0; i < n_images; ++i) {
      for (int node = r_.node_offset[static_cast<std::size_t>(i)]; node < r_.node_offset[static_cast<std::size_t>(i) + 1]; ++node) {
        const int t = r_.feature_track[static_cast<std::size_t>(node)];
        if (t < 0) continue;
        r_.elements[static_cast<std::size_t>(fill[static_cast<std::size_t>(t)]++)] =
            TrackElement{i, node - r_.node_offset[static_cast<std::size_t>(i)], 0};
      }
    }
    r_.points.assign(static_cast<std::size_t>(tracks), Eigen::Vector3d::Zero());
    r_.has_point.assign(static_cast<std::size_t>(tracks), 0);
  }

  // The initial pair: of the init_candidates verified pairs with most inliers, the one whose two-view
  // reconstruction triangulates most points with a median parallax of at least min_init_angle_rad.
  Status initialize() {
    std::vector<int> order(verified_.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      return verified_[static_cast<std::size_t>(a)].inliers.size() > verified_[static_cast<std::size_t>(b)].inliers.size();
    });
    int best = -1, best_score = 0;
    geo::Pose3d best_T;
    double best_angle = 0;
    // The best of the first init_candidates pairs; when none of them has the parallax (a slow sequence, whose
    // pairs with most inliers are neighbours), the first pair further down that has it.
    const int candidates = static_cast<int>(order.size());
    const int first_tries = std::min(opt_.init_candidates, candidates);
    std::vector<Eigen::Vector2d> p1, p2;
    std::vector<std::uint8_t> accepted;
    std::vector<Eigen::Vector3d> pts;
    TwoViewOptions tv;
    tv.threshold_px = opt_.verify_threshold_px;
    tv.min_inliers = opt_.min_verified_matches;
    tv.min_triangulated = std::max(opt_.min_init_points, opt_.min_verified_matches / 2);
    tv.gates = opt_.gates;
    for (int k = 0; k < candidates && (k < first_tries || best < 0); ++k) {
      const Verified& v = verified_[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])];
      p1.clear();
      p2.clear();
      for (const FeatureMatch& m : v.inliers) {
        p1.push_back(kp(v.i, m.a));
        p2.push_back(kp(v.j, m.b));
      }
      accepted.assign(p1.size(), 0);
      pts.assign(p1.size(), Eigen::Vector3d::Zero());
      auto two = initializeTwoView(p1, p2, in_.K, tv, accepted, pts);
      if (!two || two->median_angle_rad < opt_.min_init_angle_rad) continue;
      if (two->triangulated > best_score) {
        best_score = two->triangulated;
        best = order[static_cast<std::size_t>(k)];
        best_T = two->T_2_1;
        best_angle = two->median_angle_rad;
      }
    }
    if (best < 0) {
      return fail(Errc::kDegenerate,
                  "no initial pair with enough parallax (identical images, a pure rotation, or too few matches)");
    }
    (void)best_angle;
    const Verified& v = verified_[static_cast<std::size_t>(best)];
    r_.init_a = v.i;
    r_.init_b = v.j;
    r_.registered[static_cast<std::size_t>(v.i)] = 1;
    r_.registered[static_cast<std::size_t>(v.j)] = 1;
    r_.T_camera_world[static_cast<std::size_t>(v.i)] = geo::Pose3d();
    r_.T_camera_world[static_cast<std::size_t>(v.j)] = best_T;
    triangulateImage(v.j);
    if (r_.pointCount() < opt_.min_init_points) {
      return std::unexpected(makeError(Errc::kDegenerate, "the initial pair triangulates too few points",
                                       "%d points", r_.pointCount()));
    }
    return {};
  }

  // Pyramid spread score of an image's 2D-3D matches (COLMAP's visibility pyramid): occupied cells at 2x2,
  // 4x4 and 8x8, each weighted by its resolution, so well-spread matches beat clustered ones.
  [[nodiscard]] int nextBestView() {
    int best = -1;
    long best_score = 0;
    const double w = std::max(1, in_.width_px), h = std::max(1, in_.height_px);
    for (int i = 0; i < r_.imageCount(); ++i) {
      if (r_.registered[static_cast<std::size_t>(i)] || attempts_[static_cast<std::size_t>(i)] >= opt_.max_registration_attempts) {
        continue;
      }
      std::array<std::uint64_t, 3> cells{};  // 4 + 16 + 64 bits
      int count = 0;
      const auto& kps = in_.keypoints_px[static_cast<std::size_t>(i)];
      for (int f = 0; f < static_cast<int>(kps.size()); ++f) {
        const int t = r_.feature_track[static_cast<std::size_t>(r_.node_offset[static_cast<std::size_t>(i)] + f)];
        if (t < 0 || !r_.has_point[static_cast<std::size_t>(t)]) continue;
        ++count;
        for (int level = 0; level < 3; ++level) {
          const int d = 2 << level;
          const int cx = std::clamp(static_cast<int>(kps[static_cast<std::size_t>(f)].x() / w * d), 0, d - 1);
          const int cy = std::clamp(static_cast<int>(kps[static_cast<std::size_t>(f)].y() / h * d), 0, d - 1);
          cells[static_cast<std::size_t>(level)] |= std::uint64_t{1} << (cy * d + cx);
        }
      }
      if (count < opt_.pnp.min_inliers) continue;
      long score = 0;
      for (int level = 0; level < 3; ++level) score += static_cast<long>(std::popcount(cells[static_cast<std::size_t>(level)])) * (2 << level);
      score = score * 1000 + count;
      if (score > best_score) {
        best_score = score;
        best = i;
      }
    }
    return best;
  }

  bool registerImage(int image) {
    ++attempts_[static_cast<std::size_t>(image)];
    std::vector<Eigen::Vector3d> p;
    std::vector<Eigen::Vector2d> px;
    std::vector<int> track_of;
    const auto& kps = in_.keypoints_px[static_cast<std::size_t>(image)];
    for (int f = 0; f < static_cast<int>(kps.size()); ++f) {
      const int t = r_.feature_track[static_cast<std::size_t>(r_.node_offset[static_cast<std::size_t>(image)] + f)];
      if (t < 0 || !r_.has_point[static_cast<std::size_t>(t)]) continue;
      p.push_back(r_.points[static_cast<std::size_t>(t)]);
      px.push_back(kps[static_cast<std::size_t>(f)]);
      track_of.push_back(t);
    }
    std::vector<std::uint8_t> inl(p.size(), 0);
    auto pose = registerPnp(p, px, in_.K, opt_.pnp, inl);
    if (opt_.log) {
      char line[400];  // the reason's context is at most Error::kContextCapacity
      std::snprintf(line, sizeof line, "register image %d: %zu 2D-3D matches, %d inliers%s%s%s%s%s", image, p.size(),
                    pose ? pose->inliers : 0, pose ? "" : " (", pose ? "" : pose.error().message,
                    pose ? "" : ": ", pose ? "" : pose.error().contextView().data(), pose ? "" : ")");
      opt_.log(line);
    }
    if (!pose) return false;
    if (pose->inliers < opt_.min_pnp_inlier_ratio * static_cast<double>(p.size())) return false;
    r_.registered[static_cast<std::size_t>(image)] = 1;
    r_.T_camera_world[static_cast<std::size_t>(image)] = pose->T_camera_world;
    for (std::size_t k = 0; k < p.size(); ++k) {
      if (!inl[k]) continue;
      TrackElement* e = element(track_of[k], image);
      if (e != nullptr) e->inlier = 1;
    }
    return true;
  }

  // The pair's relative pose from its essential matrix (recoverPose: the decomposition with most inliers in
  // front of both cameras, at least half of min_verified_matches). Computed on first use, not at verification:
  // few pairs ever need it (chains like templeSparseRing's), and on the 780 pairs of the 40-image drive-by it
  // was 0.4 s of the mapping. Only the inliers go in, which is what the verification's mask selected.
  bool relativePose(Verified& v) {
    if (v.pose_tried) return v.has_pose;
    v.pose_tried = true;
    std::vector<Eigen::Vector2d> p1, p2;
    for (const FeatureMatch& m : v.inliers) {
      p1.push_back(kp(v.i, m.a));
      p2.push_back(kp(v.j, m.b));
    }
    const int n = static_cast<int>(p1.size());
    const cv::Mat m1(n, 1, CV_64FC2, p1.data()), m2(n, 1, CV_64FC2, p2.data());
    const cv::Matx33d Kcv(in_.K.fx_px, 0, in_.K.cx_px, 0, in_.K.fy_px, in_.K.cy_px, 0, 0, 1);
    cv::Matx33d R;
    cv::Vec3d t;
    if (cv::recoverPose(cv::Mat(v.E), m1, m2, cv::Mat(Kcv), R, t) < opt_.min_verified_matches / 2) return false;
    v.T_j_i = unitBaselinePose(R, t);
    v.has_pose = true;
    return true;
  }

  // Registers the unregistered image with the most verified inliers to a registered one from that pair's
  // relative pose; the scale is the median depth ratio of the points both see (>= 4 needed), and the pose must
  // then reproject most of them within max_reprojection_px. Returns the image, or -1.
  int registerFromPair() {
    std::vector<int> order(verified_.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      return verified_[static_cast<std::size_t>(a)].inliers.size() > verified_[static_cast<std::size_t>(b)].inliers.size();
    });
    std::vector<double> ratios;
    for (const int vi : order) {
      Verified& v = verified_[static_cast<std::size_t>(vi)];
      const bool ri = r_.registered[static_cast<std::size_t>(v.i)] != 0, rj = r_.registered[static_cast<std::size_t>(v.j)] != 0;
      if (ri == rj || !relativePose(v)) continue;
      const int ref = ri ? v.i : v.j, img = ri ? v.j : v.i;
      if (attempts_[static_cast<std::size_t>(img)] >= 2 * opt_.max_registration_attempts) continue;
      ++attempts_[static_cast<std::size_t>(img)];
      const geo::Pose3d T_img_ref = ri ? v.T_j_i : v.T_j_i.inverse();
      const geo::Pose3d& T_ref_world = r_.T_camera_world[static_cast<std::size_t>(ref)];
      ratios.clear();
      std::vector<std::pair<int, int>> common;  // (track, feature in img)
      for (const FeatureMatch& m : v.inliers) {
        const int f_ref = ri ? m.a : m.b, f_img = ri ? m.b : m.a;
        const int t = r_.feature_track[static_cast<std::size_t>(r_.node_offset[static_cast<std::size_t>(ref)] + f_ref)];
        if (t < 0 || !r_.has_point[static_cast<std::size_t>(t)]) continue;
        const TrackElement* e = element(t, ref);
        if (e == nullptr || !e->inlier || e->feature != f_ref) continue;
        const Eigen::Vector3d X_ref = T_ref_world * r_.points[static_cast<std::size_t>(t)];
        const TriangulationView<double> two[2] = {{geo::Pose3d(), in_.K, kp(ref, f_ref)}, {T_img_ref, in_.K, kp(img, f_img)}};
        const TriangulatedPoint<double> tp = triangulateDlt<double>(two, TriangulationGates<double>{0.0, 1e9});
        if (tp.status == TriangulationStatus::kDegenerate || tp.status == TriangulationStatus::kBehindCamera || !(tp.p_world.z() > 0)) continue;
        ratios.push_back(X_ref.z() / tp.p_world.z());
        common.emplace_back(t, f_img);
      }
      if (ratios.size() < 4) continue;
      std::nth_element(ratios.begin(), ratios.begin() + static_cast<long>(ratios.size() / 2), ratios.end());
      const double scale = ratios[ratios.size() / 2];
      geo::Pose3d T_scaled = T_img_ref;
      T_scaled.t *= scale;
      const geo::Pose3d T_img_world = T_scaled * T_ref_world;
      int good = 0;
      for (const auto& [t, f] : common) {
        bool valid = false;
        const Eigen::Vector2d r = reprojectionResidual<double>(in_.K, T_img_world, r_.points[static_cast<std::size_t>(t)], kp(img, f), nullptr, nullptr, &valid);
        good += (valid && r.norm() <= opt_.max_reprojection_px) ? 1 : 0;
      }
      if (opt_.log) {
        char line[200];
        std::snprintf(line, sizeof line, "register image %d from pair with %d: %zu shared points, %d reproject within %.1f px",
                      img, ref, common.size(), good, opt_.max_reprojection_px);
        opt_.log(line);
      }
      if (good < 4 || 2 * good < static_cast<int>(common.size())) continue;
      r_.registered[static_cast<std::size_t>(img)] = 1;
      r_.T_camera_world[static_cast<std::size_t>(img)] = T_img_world;
      for (const auto& [t, f] : common) {
        bool valid = false;
        const Eigen::Vector2d r = reprojectionResidual<double>(in_.K, T_img_world, r_.points[static_cast<std::size_t>(t)], kp(img, f), nullptr, nullptr, &valid);
        TrackElement* e = element(t, img);
        if (e != nullptr && valid && r.norm() <= opt_.max_reprojection_px) e->inlier = 1;
      }
      return img;
    }
    return -1;
  }

  TrackElement* element(int track, int image) {
    for (int e = r_.track_begin[static_cast<std::size_t>(track)]; e < r_.track_begin[static_cast<std::size_t>(track) + 1]; ++e) {
      if (r_.elements[static_cast<std::size_t>(e)].image == image) return &r_.elements[static_cast<std::size_t>(e)];
    }
    return nullptr;
  }

  // Triangulates track t from its registered views: all of them first, else the best pair that includes
  // `anchor` (when >= 0), keeping every view that then reprojects within the gate.
  bool triangulateTrack(int t, int anchor) {
    const int b = r_.track_begin[static_cast<std::size_t>(t)], e_end = r_.track_begin[static_cast<std::size_t>(t) + 1];
    views_.clear();
    view_elems_.clear();
    for (int e = b; e < e_end; ++e) {
      const TrackElement& el = r_.elements[static_cast<std::size_t>(e)];
      if (!r_.registered[static_cast<std::size_t>(el.image)]) continue;
      views_.push_back({r_.T_camera_world[static_cast<std::size_t>(el.image)], in_.K, kp(el.image, el.feature)});
      view_elems_.push_back(e);
    }
    if (views_.size() < 2) return false;
    TriangulatedPoint<double> tp = triangulateDlt<double>(views_, opt_.gates);
    if (!tp.ok() && views_.size() > 2) {
      // An outlier view spoils the joint DLT: try pairs (with the anchor when given), keep the one with most
      // views consistent with it.
      int best_support = 0;
      TriangulatedPoint<double> best;
      for (std::size_t x = 0; x < views_.size(); ++x) {
        if (anchor >= 0 && r_.elements[static_cast<std::size_t>(view_elems_[x])].image != anchor) continue;
        for (std::size_t y = 0; y < views_.size(); ++y) {
          if (y == x) continue;
          const TriangulationView<double> two[2] = {views_[x], views_[y]};
          const TriangulatedPoint<double> cand = triangulateDlt<double>(two, opt_.gates);
          if (!cand.ok()) continue;
          int support = 0;
          for (const auto& v : views_) {
            bool valid = false;
            const Eigen::Vector2d r = reprojectionResidual<double>(v.K, v.T_camera_world, cand.p_world, v.px, nullptr, nullptr, &valid);
            support += (valid && r.norm() <= opt_.gates.max_reprojection_px) ? 1 : 0;
          }
          if (support > best_support) {
            best_support = support;
            best = cand;
          }
        }
      }
      if (best_support < 2) return false;
      tp = best;
    } else if (!tp.ok()) {
      return false;
    }
    r_.points[static_cast<std::size_t>(t)] = tp.p_world;
    r_.has_point[static_cast<std::size_t>(t)] = 1;
    int support = 0;
    for (std::size_t k = 0; k < views_.size(); ++k) {
      bool valid = false;
      const Eigen::Vector2d r = reprojectionResidual<double>(views_[k].K, views_[k].T_camera_world, tp.p_world, views_[k].px,
                                                             nullptr, nullptr, &valid);
      const bool in = valid && r.norm() <= opt_.gates.max_reprojection_px;
      r_.elements[static_cast<std::size_t>(view_elems_[k])].inlier = in ? 1 : 0;
      support += in ? 1 : 0;
    }
    if (support < 2) {
      dropPoint(t);
      return false;
    }
    return true;
  }

  void dropPoint(int t) {
    r_.has_point[static_cast<std::size_t>(t)] = 0;
    for (int e = r_.track_begin[static_cast<std::size_t>(t)]; e < r_.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
      r_.elements[static_cast<std::size_t>(e)].inlier = 0;
    }
  }

  // New points from the tracks the image `image` takes part in; existing points gain this image's observation
  // when it reprojects within the gate.
  void triangulateImage(int image) {
    const auto& kps = in_.keypoints_px[static_cast<std::size_t>(image)];
    for (int f = 0; f < static_cast<int>(kps.size()); ++f) {
      const int t = r_.feature_track[static_cast<std::size_t>(r_.node_offset[static_cast<std::size_t>(image)] + f)];
      if (t < 0) continue;
      if (!r_.has_point[static_cast<std::size_t>(t)]) {
        triangulateTrack(t, image);
        continue;
      }
      TrackElement* el = element(t, image);
      if (el == nullptr || el->inlier) continue;
      bool valid = false;
      const Eigen::Vector2d r = reprojectionResidual<double>(in_.K, r_.T_camera_world[static_cast<std::size_t>(image)],
                                                             r_.points[static_cast<std::size_t>(t)], kps[static_cast<std::size_t>(f)],
                                                             nullptr, nullptr, &valid);
      if (valid && r.norm() <= opt_.max_reprojection_px) el->inlier = 1;
    }
  }

  void retriangulateAll() {
    for (int t = 0; t < r_.trackCount(); ++t) {
      if (!r_.has_point[static_cast<std::size_t>(t)]) triangulateTrack(t, -1);
    }
  }

  // The adjuster's storage follows the model: sized for exactly this problem, re-created only when a problem
  // outgrows it (at most once per adjustment; a few milliseconds each). Sizing it once for every track and
  // element of the input held ~20 MB of Jacobian blocks on a 40-image set whose model uses half of them, and
  // headroom costs as much at the last global adjustment, where the peak RSS is.
  void reserveAdjuster(int points, int observations) {
    if (points <= ba_capacity_.max_points && observations <= ba_capacity_.max_observations) return;
    ba_ = BundleAdjuster<double>();  // the old storage goes before the new is taken
    const BundleAdjusterCapacity cap{r_.imageCount(), std::max(points, ba_capacity_.max_points),
                                     std::max(observations, ba_capacity_.max_observations), opt_.ba_jobs};
    // Cannot fail: the sizes are positive, the camera count and the jobs were checked in reconstruct().
    if (auto ba = BundleAdjuster<double>::create(cap)) {
      ba_ = std::move(*ba);
      ba_capacity_ = cap;
    }
  }

  // Bundle adjustment over the cameras with variable[image] == 1 and the points `use_point`, every other
  // registered camera that sees those points held fixed; `fix_image` is held fixed too (the gauge).
  void bundleAdjust(const std::vector<std::uint8_t>& variable, const std::vector<std::uint8_t>& use_point,
                    int fix_image, int iterations, double function_tolerance) {
    int need_points = 0, need_observations = 0;
    for (int t = 0; t < r_.trackCount(); ++t) {
      if (!use_point[static_cast<std::size_t>(t)] || !r_.has_point[static_cast<std::size_t>(t)]) continue;
      ++need_points;
      for (int e = r_.track_begin[static_cast<std::size_t>(t)]; e < r_.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
        const TrackElement& el = r_.elements[static_cast<std::size_t>(e)];
        need_observations += el.inlier && r_.registered[static_cast<std::size_t>(el.image)] ? 1 : 0;
      }
    }
    if (need_points == 0) return;
    reserveAdjuster(need_points, need_observations);
    if (need_points > ba_capacity_.max_points) return;
    ba_.clear();
    std::vector<int> cam_index(static_cast<std::size_t>(r_.imageCount()), -1);
    std::vector<int> obs_track, obs_elem;
    auto camera = [&](int image) {
      int& c = cam_index[static_cast<std::size_t>(image)];
      if (c < 0) {
        const bool fixed = !variable[static_cast<std::size_t>(image)] || image == fix_image;
        c = *ba_.addCamera(r_.T_camera_world[static_cast<std::size_t>(image)], in_.K, fixed);
      }
      return c;
    };
    std::vector<int> point_track;
    for (int t = 0; t < r_.trackCount(); ++t) {
      if (!use_point[static_cast<std::size_t>(t)] || !r_.has_point[static_cast<std::size_t>(t)]) continue;
      const int p = *ba_.addPoint(r_.points[static_cast<std::size_t>(t)]);
      point_track.push_back(t);
      for (int e = r_.track_begin[static_cast<std::size_t>(t)]; e < r_.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
        const TrackElement& el = r_.elements[static_cast<std::size_t>(e)];
        if (!el.inlier || !r_.registered[static_cast<std::size_t>(el.image)]) continue;
        (void)ba_.addObservation(camera(el.image), p, kp(el.image, el.feature));
        obs_elem.push_back(e);
      }
    }
    if (ba_.observationCount() == 0) return;
    BaOptions<double> o;
    o.max_iterations = iterations;
    o.loss = opt_.loss;
    o.function_tolerance = function_tolerance;
    o.run_jobs = [](int jobs, void* context, void (*job)(void*, int)) {
      cv::parallel_for_(cv::Range(0, jobs), [&](const cv::Range& range) {
        for (int k = range.start; k < range.end; ++k) job(context, k);
      });
    };
    auto s = ba_.solve(o);
    if (!s) return;
    if (opt_.log) {
      char line[200];
      std::snprintf(line, sizeof line, "bundle adjustment: %d variable cameras, %d points, %d observations, cost %.4g -> %.4g, %d iterations (%s)",
                    s->variable_cameras, s->variable_points, s->used_observations, s->initial_cost, s->final_cost,
                    s->iterations, baTerminationName(s->termination));
      opt_.log(line);
    }
    for (int i = 0; i < r_.imageCount(); ++i) {
      const int c = cam_index[static_cast<std::size_t>(i)];
      if (c >= 0 && !ba_.cameraFixed(c)) r_.T_camera_world[static_cast<std::size_t>(i)] = ba_.pose(c);
    }
    for (std::size_t p = 0; p < point_track.size(); ++p) {
      r_.points[static_cast<std::size_t>(point_track[p])] = ba_.point(static_cast<int>(p));
    }
    // Outliers: observations that reproject too far (or behind the camera), then points left with < 2 views.
    for (int o_idx = 0; o_idx < ba_.observationCount(); ++o_idx) {
      bool valid = false;
      const Eigen::Vector2d r = ba_.residualPx(o_idx, &valid);
      if (!valid || r.norm() > opt_.max_reprojection_px) r_.elements[static_cast<std::size_t>(obs_elem[static_cast<std::size_t>(o_idx)])].inlier = 0;
    }
    for (const int t : point_track) {
      if (r_.trackLength(t) < 2) dropPoint(t);
    }
  }

  void globalBundleAdjust(double function_tolerance) {
    std::vector<std::uint8_t> variable(r_.registered.begin(), r_.registered.end());
    std::vector<std::uint8_t> use(static_cast<std::size_t>(r_.trackCount()), 1);
    bundleAdjust(variable, use, r_.init_a, opt_.global_iterations, function_tolerance);
  }

  // Local BA: the new image and the (local_window - 1) registered images sharing most points with it are
  // variable; the points they see are adjusted; other registered images that see them are fixed.
  void localBundleAdjust(int image) {
    const int n = r_.imageCount();
    std::vector<int> shared(static_cast<std::size_t>(n), 0);
    for (int t = 0; t < r_.trackCount(); ++t) {
      if (!r_.has_point[static_cast<std::size_t>(t)]) continue;
      const TrackElement* mine = element(t, image);
      if (mine == nullptr || !mine->inlier) continue;
      for (int e = r_.track_begin[static_cast<std::size_t>(t)]; e < r_.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
        const TrackElement& el = r_.elements[static_cast<std::size_t>(e)];
        if (el.inlier && el.image != image) ++shared[static_cast<std::size_t>(el.image)];
      }
    }
    std::vector<int> order(static_cast<std::size_t>(n));
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return shared[static_cast<std::size_t>(a)] > shared[static_cast<std::size_t>(b)]; });
    std::vector<std::uint8_t> variable(static_cast<std::size_t>(n), 0);
    variable[static_cast<std::size_t>(image)] = 1;
    for (int k = 0, taken = 1; k < n && taken < opt_.local_window; ++k) {
      const int i = order[static_cast<std::size_t>(k)];
      if (shared[static_cast<std::size_t>(i)] == 0) break;
      if (i == image || !r_.registered[static_cast<std::size_t>(i)]) continue;
      variable[static_cast<std::size_t>(i)] = 1;
      ++taken;
    }
    std::vector<std::uint8_t> use(static_cast<std::size_t>(r_.trackCount()), 0);
    for (int t = 0; t < r_.trackCount(); ++t) {
      if (!r_.has_point[static_cast<std::size_t>(t)]) continue;
      for (int e = r_.track_begin[static_cast<std::size_t>(t)]; e < r_.track_begin[static_cast<std::size_t>(t) + 1]; ++e) {
        const TrackElement& el = r_.elements[static_cast<std::size_t>(e)];
        if (el.inlier && variable[static_cast<std::size_t>(el.image)]) {
          use[static_cast<std::size_t>(t)] = 1;
          break;
        }
      }
    }
    // Gauge: with every registered image variable, hold the first initial image.
    bool any_fixed = false;
    for (int i = 0; i < n; ++i) any_fixed = any_fixed || (r_.registered[static_cast<std::size_t>(i)] && !variable[static_cast<std::size_t>(i)]);
    bundleAdjust(variable, use, any_fixed ? -1 : r_.init_a, opt_.local_iterations, opt_.interim_function_tolerance);
  }

  const MapperInput& in_;
  MapperOptions opt_;
  Reconstruction r_;
  std::vector<Verified> verified_;
  std::vector<int> attempts_;
  BundleAdjuster<double> ba_;
  BundleAdjusterCapacity ba_capacity_{0, 0, 0};  ///< of ba_'s storage; none until the first adjustment
  std::vector<TriangulationView<double>> views_;
  std::vector<int> view_elems_;
};

}  // namespace fovea::sfm
