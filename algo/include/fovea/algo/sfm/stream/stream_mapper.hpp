// Streaming (keyframe) monocular SfM for one moving camera: KLT tracks between frames, two-keyframe
// initialisation, per-frame pose by robust PnP against the map, keyframe insertion, multi-view triangulation of
// new landmarks, local bundle adjustment over a fixed window, relocalisation in the same map after a loss, and
// retirement of the oldest keyframes when the pools are full. Every pool is sized by StreamCapacity and taken
// once in StreamMapper::create(); process() allocates nothing after that, on any frame: the initialisation's
// relative pose is fovea's five-point MSAC and the PnP fallback and relocalisation its P3P MSAC
// (relative_pose.hpp, pnp.hpp), all fixed-size.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <type_traits>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/core/image_view.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "fovea/algo/sfm/bundle_adjuster.hpp"
#include "fovea/algo/sfm/pnp.hpp"
#include "fovea/algo/sfm/stream/klt.hpp"
#include "fovea/algo/sfm/stream/patch_descriptor.hpp"
#include "fovea/algo/sfm/triangulation.hpp"
#include "fovea/algo/sfm/two_view.hpp"

namespace fovea::sfm::stream {

/// Sizes of every pool. Observations are per keyframe: max_keyframes x max_features slots.
struct StreamCapacity {
  int width_px = 0;
  int height_px = 0;
  int max_keyframes = 64;       ///< map keyframes; the oldest retire when full
  int max_landmarks = 8192;     ///< map points; the oldest keyframes retire when fewer than max_features are free
  int max_features = 300;       ///< tracks per frame, and observations per keyframe
  int window_keyframes = 7;     ///< variable keyframes of the local bundle adjustment (Basalt keeps 7)
  int max_fixed_keyframes = 12; ///< older keyframes that see the window's points, held fixed in it
  int pyramid_levels = 3;
};

struct StreamOptions {
  CornerOptions corners{};
  KltOptions klt{};  ///< frame-to-frame tracking
  /// With klt_fb_px > 0 every track must also come back to within this many pixels of where it started when
  /// tracked backwards (a forward-backward check). Off by default; for fast, blurred footage take it with
  /// klt.skip_flat_coarse_levels and a lower klt.min_eigen (the sfm pipeline's `klt_*` options), measured in
  /// docs/SFM.md "Streaming: tracking fast, blurred footage".
  float klt_fb_px = 0.0f;
  int min_init_tracks = 30;            ///< fewer tracks since the reference frame restart initialisation
  double init_min_parallax_px = 0.04;  ///< median track displacement before trying to initialise, x image width
  double init_min_angle_deg = 2.0;     ///< median triangulation angle of the two-view points
  int init_retry_frames = 4;           ///< ... or try every this many frames anyway
  int init_min_points = 25;
  TwoViewOptions two_view{EssentialMethod::kFivePoint, 1.0, 0.999, 1000, 25, 20, TriangulationGates<double>{}};
  double pnp_threshold_px = 2.5;       ///< inlier test of per-frame tracking
  int min_tracking_inliers = 20;       ///< fewer is "lost"
  double keyframe_fraction = 0.8;      ///< new keyframe when inliers fall under this x the reference keyframe's
  int max_keyframe_interval = 10;      ///< ... or after this many frames
  int min_keyframe_inliers = 40;       ///< ... or when fewer landmarks than this are tracked
  TriangulationGates<double> gates{1.0 * 3.14159265358979323846 / 180.0, 2.0};
  double ba_huber_px = 1.0;
  int ba_iterations = 8;
  double outlier_px = 3.0;             ///< keyframe observations beyond this after local BA are dropped
  /// Relocalisation: after a loss the map is kept and each frame tries to find its pose in it (descriptor
  /// matches for a rough pose, then the newest keyframe's landmarks tracked from its image: relocalise()); this
  /// many frames without success start a new map instead (0: start one at once, no relocalisation).
  int relocalise_frames = 30;
  int relocalise_min_inliers = 30;     ///< inliers of the refined pose that accept a relocalisation
  int relocalise_max_distance = 64;    ///< of 256 descriptor bits, for a match (and under 0.8x the second best)
  /// A landmark is a candidate for a corner within this fraction of the image width of where the last tracked
  /// pose projects it: the camera is near where it was lost, and nearby competitors only make the ratio test
  /// pass where the whole map's look-alikes would not.
  double relocalise_search_fraction = 0.15;
  /// While relocalising, new corners are tracked from the lost frames as an initialisation would; when that
  /// initialisation succeeds before a relocalisation does, the old map is dropped then and there for the new one
  /// (map_id increments) instead of after relocalise_frames attempts. A camera that turned to ground its map never
  /// saw (a robot's whip turn) gets a pose again within frames; one that comes back to its map relocalises first,
  /// since an initialisation needs several frames of parallax.
  bool initialise_while_lost = true;
  /// The rotation prior (process()'s R_cur_prev: the robot's gyro) is checked against the tracked poses. A frame
  /// posed in the same map as the last pose, with a prior on every frame since, compares the rotation tracked
  /// since that pose with the priors' product:
  /// - more than prior_check_deg + prior_check_fraction x the tracked turn apart (a gyro with the wrong sign, unit
  ///   or axis, one re-zeroed mid-run), the prior is distrusted: not used until prior_retrust_checks checks in a
  ///   row agree within half that band while the camera turns at least prior_retrust_min_turn_deg (a still camera
  ///   agrees with any gyro; the narrower band keeps a gyro that is wrong by a little from flapping in and out);
  /// - a prior is confirmed by one such close check while turning; until then it is used only while tracking, where
  ///   the checks are, and not by an initialisation or relocalisation, which nothing could check.
  /// A right gyro differs by 0.01-0.3 deg, at most 0.8, on the simulator's recordings (docs/SFM.md, "the gyro's
  /// check").
  double prior_check_deg = 1.0;
  double prior_check_fraction = 0.1;
  int prior_retrust_checks = 5;
  double prior_retrust_min_turn_deg = 1.0;
};

/// `o` with the KLT set for fast, blurred footage: flat coarse levels passed down, a 10x lower flatness floor,
/// the forward-backward check at 0.5 px (the sfm pipeline's klt_min_eigen=1e-5, klt_skip_flat_coarse=true,
/// klt_fb_px=0.5; measured in docs/SFM.md "Streaming: tracking fast, blurred footage").
[[nodiscard]] inline StreamOptions withFastFootageKlt(StreamOptions o) {
  o.klt.min_eigen = 1e-5f;
  o.klt.skip_flat_coarse_levels = true;
  o.klt_fb_px = 0.5f;
  return o;
}

enum class TrackingState : std::uint8_t { kInitialising, kTracking, kLost };

constexpr const char* trackingStateName(TrackingState s) {
  switch (s) {
    case TrackingState::kInitialising: return "initialising";
    case TrackingState::kTracking: return "tracking";
    case TrackingState::kLost: return "lost";
  }
  return "unknown";
}

/// What became of a frame's rotation prior (process()'s R_cur_prev).
enum class PriorUse : std::uint8_t {
  kNone,        ///< none was given
  kUsed,        ///< it predicted the tracks and the pose
  kUnchecked,   ///< not used: no check has confirmed the prior yet, and without a map none can (initialising, lost)
  kDistrusted,  ///< not used: it disagreed with the tracked poses and has not agreed again since
};

constexpr const char* priorUseName(PriorUse u) {
  switch (u) {
    case PriorUse::kNone:
      return "none";
    case PriorUse::kUsed:
      return "used";
    case PriorUse::kUnchecked:
      return "unchecked";
    case PriorUse::kDistrusted:
      return "distrusted";
  }
  return "unknown";
}

/// One frame's outcome. The pose is valid only in kTracking (a lost frame has no pose, never the last one).
struct StreamFrameResult {
  TrackingState state = TrackingState::kInitialising;
  bool keyframe = false;
  bool pose_valid = false;
  geo::Pose3d T_world_camera;  ///< world = the map's frame (the first keyframe's camera), arbitrary scale
  int tracks = 0;              ///< KLT tracks alive after this frame
  int tracked_landmarks = 0;   ///< 2D-3D matches used for the pose
  int inliers = 0;             ///< of those, within pnp_threshold_px
  int keyframes = 0;           ///< in the map
  int landmarks = 0;
  int map_id = 0;              ///< increments at every re-initialisation (a new map with its own frame and scale)
  int new_landmarks = 0;       ///< created at this keyframe
  int multiview_landmarks = 0; ///< of those, triangulated from three or more keyframes
  int retriangulated_landmarks = 0; ///< of those, triangulated only with the local adjustment's poses
  int retired_keyframes = 0;   ///< at this frame
  int ba_observations = 0;     ///< in this keyframe's local bundle adjustment
  bool used_fallback = false;  ///< the pose came from the PnP RANSAC fallback (the motion prior failed)
  bool relocalised = false;    ///< lost before, this frame found its pose in the same map again (a keyframe)
  /// What became of this frame's rotation prior (the gyro's: process()'s R_cur_prev; StreamOptions::prior_check_deg).
  PriorUse rotation_prior_use = PriorUse::kNone;
  bool rotation_prior_checked = false;  ///< this frame's pose checked the priors since the last pose ...
  double rotation_prior_error_rad = 0;  ///< ... and differs from their rotation by this angle
};

/// A map keyframe as read out for export (COLMAP model, trajectory).
struct StreamKeyframeView {
  std::int64_t frame_index = 0;
  geo::Pose3d T_camera_world;
};

/// The local bundle adjustment's scalar on this build: float on the ARM targets, double on the host
/// (`-DFOVEA_SFM_STREAM_BA_FLOAT=0|1` overrides). The "float on target": half the bytes of every 6x6, 6x3
/// and 3x3 block, and NEON's four float lanes; the host runs double, and the tests run both
/// (stream_mapper_test.cpp: the same sequence, the same accuracy bounds).
#ifndef FOVEA_SFM_STREAM_BA_FLOAT
#if defined(__aarch64__) || defined(__arm__)
#define FOVEA_SFM_STREAM_BA_FLOAT 1
#else
#define FOVEA_SFM_STREAM_BA_FLOAT 0
#endif
#endif
using StreamBaScalar = std::conditional_t<FOVEA_SFM_STREAM_BA_FLOAT != 0, float, double>;

/// The mapper; BaS is the local bundle adjustment's scalar (everything else is double: poses, landmarks,
/// triangulation and per-frame PnP).
template <class BaS>
class BasicStreamMapper {
 public:
  BasicStreamMapper() = default;

  /// Takes every pool. kInvalidConfig for non-positive sizes or a window larger than the keyframe pool.
  [[nodiscard]] static Expected<BasicStreamMapper> create(const StreamCapacity& cap, const geo::CameraIntrinsics& K,
                                                     const StreamOptions& options = {}) {
    if (cap.width_px <= 0 || cap.height_px <= 0 || cap.max_keyframes < 3 || cap.max_landmarks < cap.max_features ||
        cap.max_features < 20 || cap.window_keyframes < 2 || cap.window_keyframes > cap.max_keyframes - 1 ||
        cap.max_fixed_keyframes < 0) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "streaming SfM capacity out of range",
                                       "%dx%d, keyframes %d, landmarks %d, features %d, window %d", cap.width_px,
                                       cap.height_px, cap.max_keyframes, cap.max_landmarks, cap.max_features,
                                       cap.window_keyframes));
    }
    if (!(K.fx > 0 && K.fy > 0)) return fail(Errc::kInvalidConfig, "streaming SfM needs intrinsics (fx, fy > 0)");
    BasicStreamMapper m;
    m.cap_ = cap;
    m.options_ = options;
    m.intrinsics_ = K;
    m.K_ = Pinhole<double>{K.fx, K.fy, K.cx, K.cy};
    auto p0 = Pyramid::create(cap.width_px, cap.height_px, cap.pyramid_levels);
    if (!p0) return std::unexpected(p0.error());
    auto p1 = Pyramid::create(cap.width_px, cap.height_px, cap.pyramid_levels);
    if (!p1) return std::unexpected(p1.error());
    auto pk = Pyramid::create(cap.width_px, cap.height_px, cap.pyramid_levels);
    if (!pk) return std::unexpected(pk.error());
    m.pyr_[0] = std::move(*p0);
    m.pyr_[1] = std::move(*p1);
    m.kf_pyr_ = std::move(*pk);
    const auto nf = static_cast<std::size_t>(cap.max_features);
    const auto nk = static_cast<std::size_t>(cap.max_keyframes);
    const auto nl = static_cast<std::size_t>(cap.max_landmarks);
    m.tracks_.assign(nf, Track{});
    m.kf_raw_.assign(nf, Eigen::Vector2f::Zero());
    m.kf_landmark_.assign(nf, -1);
    m.keyframes_.assign(nk, Keyframe{});
    m.kf_order_.assign(nk, -1);
    m.kf_free_.assign(nk, 0);
    m.obs_.assign(nk * nf, Observation{});
    m.landmarks_.assign(nl, Landmark{});
    m.lm_free_.assign(nl, 0);
    m.corners_.assign(nf, Eigen::Vector2f::Zero());
    m.occupied_.assign(static_cast<std::size_t>(options.corners.grid_cols * options.corners.grid_rows), 0);
    // The 2D-3D buffers hold a tracked frame's matches or a relocalisation's descriptor matches (up to one per
    // corner of its finer grid); index_ only ever a tracked frame's or a keyframe's tracks.
    m.p_world_.assign(4 * nf, Eigen::Vector3d::Zero());
    m.px_.assign(4 * nf, Eigen::Vector2d::Zero());
    m.px2_.assign(nf, Eigen::Vector2d::Zero());
    m.use_.assign(4 * nf, 0);
    m.index_.assign(nf, 0);
    m.accepted_.assign(nf, 0);
    m.scratch_d_.assign(nf, 0.0);
    // Relocalisation detects on a grid twice as fine each way: four times the corners of a tracked frame.
    const std::size_t nr = 4 * nf;
    m.reloc_occupied_.assign(4 * static_cast<std::size_t>(options.corners.grid_cols * options.corners.grid_rows), 0);
    m.reloc_corners_.assign(nr, Eigen::Vector2f::Zero());
    m.reloc_px_.assign(nr, Eigen::Vector2d::Zero());
    m.corner_desc_.assign(nr, PatchDescriptor{});
    m.match_best_.assign(nr, 0);
    m.match_second_.assign(nr, 0);
    m.match_landmark_.assign(nr, -1);
    const BundleAdjusterCapacity bc = adjusterCapacity(cap);
    auto ba = BundleAdjuster<BaS>::create(bc);
    if (!ba) return std::unexpected(ba.error());
    m.ba_ = std::move(*ba);
    m.ba_obs_kf_.assign(static_cast<std::size_t>(bc.max_observations), 0);
    m.ba_obs_slot_.assign(static_cast<std::size_t>(bc.max_observations), 0);
    m.ba_point_lm_.assign(static_cast<std::size_t>(bc.max_points), 0);
    m.ba_cam_kf_.assign(static_cast<std::size_t>(bc.max_cameras), 0);
    m.resetMap();
    m.map_id_ = 0;
    return m;
  }

  [[nodiscard]] const StreamCapacity& capacity() const { return cap_; }
  [[nodiscard]] const StreamOptions& options() const { return options_; }

  /// What create(cap, K, options) takes, without taking it: arenaBytes() of the mapper it makes.
  [[nodiscard]] static std::size_t arenaBytesFor(const StreamCapacity& cap, const StreamOptions& options = {}) {
    const auto nf = static_cast<std::size_t>(std::max(0, cap.max_features));
    const auto nk = static_cast<std::size_t>(std::max(0, cap.max_keyframes));
    const auto nl = static_cast<std::size_t>(std::max(0, cap.max_landmarks));
    const auto cells = static_cast<std::size_t>(std::max(0, options.corners.grid_cols * options.corners.grid_rows));
    const BundleAdjusterCapacity bc = adjusterCapacity(cap);
    return 3 * Pyramid::bytesFor(cap.width_px, cap.height_px, cap.pyramid_levels) +
           nf * (sizeof(Eigen::Vector2f) + sizeof(int)) + nf * sizeof(Track) +
           nk * sizeof(Keyframe) + (2 * nk + nl) * sizeof(int) + nk * nf * sizeof(Observation) + nl * sizeof(Landmark) +
           nf * sizeof(Eigen::Vector2f) + cells + 4 * nf * sizeof(Eigen::Vector3d) + 5 * nf * sizeof(Eigen::Vector2d) +
           5 * nf + nf * sizeof(int) + nf * sizeof(double) + 4 * cells +
           4 * nf * (sizeof(Eigen::Vector2f) + sizeof(Eigen::Vector2d) + sizeof(PatchDescriptor) + 3 * sizeof(int)) +
           (2 * static_cast<std::size_t>(bc.max_observations) + static_cast<std::size_t>(bc.max_points) +
            static_cast<std::size_t>(bc.max_cameras)) *
               sizeof(int) +
           BundleAdjuster<BaS>::arenaBytesFor(bc);
  }

  /// Bytes held by the pools, pyramids and the bundle adjuster (printed at start-up). create() takes exactly
  /// these (checked against the allocator's byte count in stream_mapper_test.cpp).
  [[nodiscard]] std::size_t arenaBytes() const { return arenaBytesFor(cap_, options_); }

  /// Processes one gray frame. Errors only for a frame of the wrong size; losing track is a result (kLost).
  /// `R_cur_prev`, when given, is the camera's rotation from the previous frame to this one from another sensor
  /// (the robot's gyro: gyro_prior.hpp), a vector in the previous camera frame to this one's. It predicts
  /// where every track lands (the pure-rotation homography), replaces the constant-velocity rotation of the
  /// pose prior, and, while lost, turns the relocalisation's prior with the camera; unless the tracked poses have
  /// shown it wrong, or it is not yet confirmed and there is no map to check it (StreamOptions::prior_check_deg;
  /// out.rotation_prior_use says which).
  [[nodiscard]] Status process(GrayView image, std::int64_t frame_index, StreamFrameResult& out,
                               const Eigen::Matrix3d* R_cur_prev = nullptr) {
    out = StreamFrameResult{};
    const bool given = R_cur_prev != nullptr;
    if (given) {
      prior_since_pose_ = *R_cur_prev * prior_since_pose_;
    } else {
      prior_chain_ = false;
    }
    // An unconfirmed prior is not let near an initialisation or a relocalisation: without poses nothing there can
    // check it, and a wrong one (a flipped sign) delays the map it would start (docs/SFM.md "the gyro's check").
    const bool checkable = prior_confirmed_ || state_ == TrackingState::kTracking;
    has_rotation_prior_ = given && prior_trusted_ && checkable;
    if (has_rotation_prior_) {
      R_prior_ = *R_cur_prev;
      R_since_pose_ = R_prior_ * R_since_pose_;
    } else {
      R_since_pose_.setIdentity();  // a frame without one: the last pose itself is the best guess, as without any
    }
    const geo::Pose3d T_last_cw = last_T_cw_;
    const bool comparable = given && prior_chain_;  // (a chain starts only at a pose)
    const int last_map = pose_map_id_;
    const Status status = processFrame(image, frame_index, out);
    out.rotation_prior_use = !given                ? PriorUse::kNone
                             : has_rotation_prior_ ? PriorUse::kUsed
                             : !prior_trusted_     ? PriorUse::kDistrusted
                                                   : PriorUse::kUnchecked;
    if (out.pose_valid) {
      if (comparable && out.map_id == last_map) checkPrior(T_last_cw, out);
      // last_T_cw_ is this frame's pose: both products start again from it.
      R_since_pose_.setIdentity();
      prior_since_pose_.setIdentity();
      prior_chain_ = true;
      pose_map_id_ = out.map_id;
    }
    return status;
  }

 private:
  Status processFrame(GrayView image, std::int64_t frame_index, StreamFrameResult& out) {
    Pyramid& cur = pyr_[cur_];
    FOVEA_TRY(cur.build(image));
    const Pyramid& prev = pyr_[1 - cur_];
    const bool have_prev = have_prev_;
    have_prev_ = true;
    cur_ = 1 - cur_;  // the pyramid just built is "prev" for the next frame
    out.map_id = map_id_;

    if (state_ == TrackingState::kLost) {
      if (relocalising_) {
        // Lost with the map kept: this frame is matched against it (the map's tracks ended with the loss).
        relocalise(cur, frame_index, out);
        if (state_ == TrackingState::kLost && options_.initialise_while_lost && have_prev) {
          // Still lost: the initialisation tracks started at the loss move on, and may make a new map.
          trackKlt(prev, cur);
          tryInitialise(cur, frame_index, out);
        }
        fillCounts(out);
        out.state = state_;
        out.map_id = map_id_;
        return {};
      }
      // The previous frame was lost and its map is gone: start a new one from this frame.
      state_ = TrackingState::kInitialising;
    }
    if (!have_prev || track_count_ == 0) {
      startInitialisation(cur, frame_index);
      fillCounts(out);
      out.state = state_;
      return {};
    }
    trackKlt(prev, cur);
    if (state_ == TrackingState::kInitialising) {
      tryInitialise(cur, frame_index, out);
    } else {
      trackFrame(cur, frame_index, out);
    }
    fillCounts(out);
    out.state = state_;
    out.map_id = map_id_;
    return {};
  }

 public:
  /// The map's keyframes, oldest first (for export; call off the frame path).
  template <class F>
  void forEachKeyframe(F&& f) const {
    for (int i = 0; i < kf_count_; ++i) {
      const Keyframe& k = keyframes_[static_cast<std::size_t>(kf_order_[static_cast<std::size_t>(i)])];
      f(StreamKeyframeView{k.frame_index, k.T_cw}, i);
    }
  }
  /// Every observation of keyframe i (order of forEachKeyframe): f(landmark index, undistorted px).
  template <class F>
  void forEachObservation(int i, F&& f) const {
    const int slot = kf_order_[static_cast<std::size_t>(i)];
    const Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
    for (int o = 0; o < k.obs_count; ++o) {
      const Observation& ob = obs_[obsIndex(slot, o)];
      if (ob.enabled) f(ob.landmark, ob.px);
    }
  }
  /// Every landmark: f(index, p_world, gray value).
  template <class F>
  void forEachLandmark(F&& f) const {
    for (std::size_t i = 0; i < landmarks_.size(); ++i) {
      if (landmarks_[i].used) f(static_cast<int>(i), landmarks_[i].p, landmarks_[i].gray);
    }
  }
  [[nodiscard]] int keyframeCount() const { return kf_count_; }
  [[nodiscard]] int landmarkCount() const { return lm_count_; }
  [[nodiscard]] TrackingState state() const { return state_; }

 private:
  /// A keyframe a track without a landmark passed through: where it was seen there.
  struct TrackView {
    Eigen::Vector2d px = Eigen::Vector2d::Zero();
    int kf = -1;
    std::uint32_t uid = 0;
  };
  /// Keyframes between a track's birth and its triangulation that it keeps, newest last: the landmark is
  /// triangulated from all of them and observed in each (multi-view, not only the two ends).
  static constexpr int kTrackMidViews = 3;
  /// Track::landmark of a track whose triangulation waits for the local adjustment's poses (see retriangulate).
  static constexpr int kRetriangulate = -3;
  /// Relocalisation's first step: consistent descriptor matches that make a rough pose.
  static constexpr int kRoughMinInliers = 12;
  struct Track {
    Eigen::Vector2f raw = Eigen::Vector2f::Zero();  ///< distorted pixel in the current frame
    Eigen::Vector2d px = Eigen::Vector2d::Zero();   ///< undistorted
    Eigen::Vector2d birth_px = Eigen::Vector2d::Zero();
    int landmark = -1;
    int birth_kf = -1;        ///< keyframe slot where the track started (-1 during initialisation)
    std::uint32_t birth_uid = 0;
    TrackView mid[kTrackMidViews];
    int mid_count = 0;
    std::uint8_t gray = 0;
  };
  struct Keyframe {
    geo::Pose3d T_cw;
    std::int64_t frame_index = 0;
    std::uint32_t uid = 0;
    int obs_count = 0;
    int tracked_inliers = 0;
    std::uint32_t ba_stamp = 0;
    bool used = false;
  };
  struct Observation {
    Eigen::Vector2d px = Eigen::Vector2d::Zero();
    int landmark = -1;
    bool enabled = false;
  };
  struct Landmark {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    /// Its appearance at the newest keyframe that tracked it (for relocalisation). Every landmark has one: it is
    /// made at a keyframe from a live track, and rememberKeyframe() describes every live track's landmark.
    PatchDescriptor desc;
    int n_obs = 0;
    std::uint32_t ba_stamp = 0;
    std::uint32_t mark = 0;    ///< relocalisation's "already a candidate in this attempt" stamp
    int ba_index = -1;
    std::uint8_t gray = 0;
    bool used = false;
  };

  // The local adjustment's problem: the window and its fixed observers, the window's points, every camera's
  // observations.
  [[nodiscard]] static BundleAdjusterCapacity adjusterCapacity(const StreamCapacity& cap) {
    BundleAdjusterCapacity bc;
    bc.max_cameras = cap.window_keyframes + cap.max_fixed_keyframes;
    bc.max_points = std::min(cap.max_landmarks, cap.window_keyframes * cap.max_features);
    bc.max_observations = bc.max_cameras * cap.max_features;
    return bc;
  }

  [[nodiscard]] std::size_t obsIndex(int slot, int o) const {
    return static_cast<std::size_t>(slot) * static_cast<std::size_t>(cap_.max_features) + static_cast<std::size_t>(o);
  }

  void fillCounts(StreamFrameResult& out) const {
    out.tracks = track_count_;
    out.keyframes = kf_count_;
    out.landmarks = lm_count_;
  }

  void resetMap(bool keep_tracks = false) {
    for (auto& k : keyframes_) k = Keyframe{};
    for (auto& l : landmarks_) l = Landmark{};
    kf_count_ = 0;
    lm_count_ = 0;
    for (int i = 0; i < cap_.max_keyframes; ++i) kf_free_[static_cast<std::size_t>(i)] = cap_.max_keyframes - 1 - i;
    kf_free_count_ = cap_.max_keyframes;
    for (int i = 0; i < cap_.max_landmarks; ++i) lm_free_[static_cast<std::size_t>(i)] = cap_.max_landmarks - 1 - i;
    lm_free_count_ = cap_.max_landmarks;
    if (!keep_tracks) track_count_ = 0;
    state_ = TrackingState::kInitialising;
    have_velocity_ = false;
    relocalising_ = false;
    kf_saved_ = 0;
  }

  Eigen::Vector2d undistort(const Eigen::Vector2f& raw) const {
    const Eigen::Vector2d p = raw.cast<double>();
    if (intrinsics_.model == geo::DistortionModel::kNone) return p;
    auto u = geo::undistortPixel<double>(intrinsics_, p);
    return u ? *u : p;
  }

  std::uint8_t grayAt(const Pyramid& pyr, const Eigen::Vector2f& raw) const {
    const int x = std::clamp(static_cast<int>(raw.x() + 0.5f), 0, pyr.width(0) - 1);
    const int y = std::clamp(static_cast<int>(raw.y() + 0.5f), 0, pyr.height(0) - 1);
    return pyr.at(0, x, y);
  }

  // New tracks in grid cells without one, born at keyframe `slot` (-1 during initialisation).
  void detectNew(const Pyramid& pyr, int slot) {
    const CornerOptions& co = options_.corners;
    std::fill(occupied_.begin(), occupied_.end(), std::uint8_t{0});
    const float cw = static_cast<float>((pyr.width(0) + co.grid_cols - 1) / co.grid_cols);
    const float ch = static_cast<float>((pyr.height(0) + co.grid_rows - 1) / co.grid_rows);
    for (int i = 0; i < track_count_; ++i) {
      const Eigen::Vector2f& p = tracks_[static_cast<std::size_t>(i)].raw;
      const int cx = std::clamp(static_cast<int>(p.x() / cw), 0, co.grid_cols - 1);
      const int cy = std::clamp(static_cast<int>(p.y() / ch), 0, co.grid_rows - 1);
      occupied_[static_cast<std::size_t>(cy * co.grid_cols + cx)] = 1;
    }
    const int room = cap_.max_features - track_count_;
    if (room <= 0) return;
    const int n = detectCorners(pyr, co, occupied_, std::span(corners_).first(static_cast<std::size_t>(room)));
    const std::uint32_t uid = slot >= 0 ? keyframes_[static_cast<std::size_t>(slot)].uid : 0;
    for (int i = 0; i < n; ++i) {
      Track& t = tracks_[static_cast<std::size_t>(track_count_++)];
      t.raw = corners_[static_cast<std::size_t>(i)];
      t.px = undistort(t.raw);
      t.birth_px = t.px;
      t.landmark = -1;
      t.birth_kf = slot;
      t.birth_uid = uid;
      t.mid_count = 0;
      t.gray = grayAt(pyr, t.raw);
    }
  }

  void startInitialisation(const Pyramid& cur, std::int64_t frame_index) {
    track_count_ = 0;
    init_frame_ = frame_index;
    detectNew(cur, -1);
  }

  // Moves every alive track by KLT; the prior of a track with a landmark is its projection under the predicted
  // pose (predictedPose), else, with a rotation prior, where that rotation takes it, else its last position.
  // Dead tracks are compacted away.
  void trackKlt(const Pyramid& prev, const Pyramid& cur) {
    const geo::Pose3d predicted = predictedPose();
    const bool predict = state_ == TrackingState::kTracking && intrinsics_.model == geo::DistortionModel::kNone;
    // Tracks without a landmark (all of them before a map) by the pure rotation: right for distant points, and
    // closer than the last position for near ones whenever the camera turns more than it moves.
    const bool rotate = has_rotation_prior_ && intrinsics_.model == geo::DistortionModel::kNone;
    int kept = 0;
    for (int i = 0; i < track_count_; ++i) {
      Track t = tracks_[static_cast<std::size_t>(i)];
      if (trackOne(prev, cur, predicted, predict, rotate, t)) tracks_[static_cast<std::size_t>(kept++)] = t;
    }
    track_count_ = kept;
  }

  // This frame's pose before tracking: the last pose moved by the constant velocity, its rotation replaced by
  // the rotation prior when there is one.
  [[nodiscard]] geo::Pose3d predictedPose() const {
    const geo::Pose3d moved = have_velocity_ ? velocity_ * last_T_cw_ : last_T_cw_;
    if (!has_rotation_prior_) return moved;
    // The camera centre where the constant velocity puts it, the rotation the prior's.
    const Eigen::Vector3d centre = -(moved.R.transpose() * moved.t);
    const Eigen::Matrix3d R = R_prior_ * last_T_cw_.R;
    return geo::Pose3d(R, -(R * centre));
  }

  // The tracked rotation since the last pose against the priors' product over the same frames: a disagreement
  // stops the prior's use (prior_trusted_), close agreements while turning confirm it (prior_confirmed_) or bring
  // it back (StreamOptions::prior_check_deg).
  void checkPrior(const geo::Pose3d& T_last_cw, StreamFrameResult& out) {
    const Eigen::Matrix3d R_cur_last = out.T_world_camera.R.transpose() * T_last_cw.R.transpose();
    const double turn_rad = Eigen::AngleAxisd(R_cur_last).angle();
    const double error_rad = Eigen::AngleAxisd(prior_since_pose_.transpose() * R_cur_last).angle();
    out.rotation_prior_checked = true;
    out.rotation_prior_error_rad = error_rad;
    const double band_rad = options_.prior_check_deg * geo::kRadPerDeg + options_.prior_check_fraction * turn_rad;
    if (error_rad > band_rad) {
      prior_trusted_ = prior_confirmed_ = false;
      prior_agreements_ = 0;
      return;
    }
    if (turn_rad < options_.prior_retrust_min_turn_deg * geo::kRadPerDeg) return;
    prior_agreements_ = error_rad <= 0.5 * band_rad ? prior_agreements_ + 1 : 0;
    if (!prior_trusted_) prior_trusted_ = prior_agreements_ >= options_.prior_retrust_checks;
    if (prior_trusted_ && prior_agreements_ > 0) prior_confirmed_ = true;
  }

  // Where the pure rotation R_prior_ takes pixel `raw` (undistorted = raw: no distortion); false, `out`
  // untouched, when it goes behind the camera.
  [[nodiscard]] bool rotateGuess(const Eigen::Vector2f& raw, Eigen::Vector2f& out) const {
    const Eigen::Vector3d ray = K_.normalised(raw.cast<double>());
    Eigen::Vector2d u;
    if (!K_.project(R_prior_ * ray, u)) return false;
    out = u.cast<float>();
    return true;
  }

  // One track into `cur`, from the prediction (the landmark's projection or the rotation's) and, failing that,
  // from its last position (a bad prior must not kill a good track); each attempt must also come back into
  // `prev` within klt_fb_px of where it started (a wrong prior's guess can end on a look-alike that fails only
  // this). Moves the track on success.
  bool trackOne(const Pyramid& prev, const Pyramid& cur, const geo::Pose3d& predicted, bool predict, bool rotate,
                Track& t) const {
    const bool from_landmark = predict && t.landmark >= 0;
    Eigen::Vector2f guess = t.raw;
    Eigen::Vector2d u;
    bool predicted_guess = false;
    if (from_landmark && K_.project(predicted * landmarks_[static_cast<std::size_t>(t.landmark)].p, u)) {
      guess = u.cast<float>();
      predicted_guess = true;
    } else if (rotate) {
      predicted_guess = rotateGuess(t.raw, guess);  // untouched (the last position) when it fails
    }
    const float fb = options_.klt_fb_px;
    auto attempt = [&](Eigen::Vector2f& at) {
      if (!trackPoint(prev, cur, t.raw, at, options_.klt)) return false;
      if (fb <= 0) return true;
      Eigen::Vector2f back = t.raw;
      return trackPoint(cur, prev, at, back, options_.klt) && (back - t.raw).squaredNorm() <= fb * fb;
    };
    if (!attempt(guess)) {
      guess = t.raw;
      if (!predicted_guess || !attempt(guess)) return false;
    }
    t.raw = guess;
    t.px = undistort(guess);
    return true;
  }

  // Initialisation: once the tracks since the reference frame have moved enough, the two-view geometry; on
  // success the reference frame and this one become the first two keyframes.
  // Lost (relocalising), the map is still the old one: it is dropped only once the two-view geometry succeeds,
  // and the tracks survive that.
  void tryInitialise(const Pyramid& cur, std::int64_t frame_index, StreamFrameResult& out) {
    if (track_count_ < options_.min_init_tracks) {
      startInitialisation(cur, frame_index);
      return;
    }
    int n = 0;
    for (int i = 0; i < track_count_; ++i) {
      const Track& t = tracks_[static_cast<std::size_t>(i)];
      px_[static_cast<std::size_t>(n)] = t.birth_px;
      px2_[static_cast<std::size_t>(n)] = t.px;
      scratch_d_[static_cast<std::size_t>(n)] = (t.px - t.birth_px).norm();
      ++n;
    }
    const auto un = static_cast<std::size_t>(n);
    std::nth_element(scratch_d_.begin(), scratch_d_.begin() + static_cast<std::ptrdiff_t>(un / 2),
                     scratch_d_.begin() + static_cast<std::ptrdiff_t>(un));
    // Image motion alone can hide parallax (a sideways move with a yaw that cancels it on distant points), so
    // the two-view geometry is also tried every init_retry_frames frames; its angle gate decides.
    const std::int64_t since = frame_index - init_frame_;
    if (scratch_d_[un / 2] < options_.init_min_parallax_px * cap_.width_px &&
        (since < options_.init_retry_frames || since % options_.init_retry_frames != 0)) {
      return;
    }
    auto tv = initializeTwoView(std::span<const Eigen::Vector2d>(px_).first(un),
                                std::span<const Eigen::Vector2d>(px2_).first(un), K_, options_.two_view,
                                std::span(accepted_).first(un), std::span(p_world_).first(un));
    if (!tv || tv->triangulated < options_.init_min_points ||
        tv->median_angle_rad < options_.init_min_angle_deg * 3.14159265358979323846 / 180.0) {
      // Not enough parallax yet (or a pure rotation): keep tracking from the same reference, unless the
      // reference is far behind (a failing essential matrix with large motion: start again).
      if (tv && tv->median_angle_rad >= options_.init_min_angle_deg * 3.14159265358979323846 / 180.0) {
        startInitialisation(cur, frame_index);
      }
      return;
    }
    if (state_ == TrackingState::kLost) {
      ++map_id_;
      resetMap(/*keep_tracks=*/true);
    }
    const int k0 = addKeyframe(geo::Pose3d(), init_frame_);
    const int k1 = addKeyframe(tv->T_2_1, frame_index);
    int kept = 0;
    for (int i = 0; i < track_count_; ++i) {
      Track t = tracks_[static_cast<std::size_t>(i)];
      if (accepted_[static_cast<std::size_t>(i)]) {
        const int lm = newLandmark(p_world_[static_cast<std::size_t>(i)], t.gray);
        if (lm < 0) continue;
        addObservation(k0, lm, t.birth_px);
        addObservation(k1, lm, t.px);
        t.landmark = lm;
      } else {
        t.landmark = -1;
        t.birth_kf = k1;  // its first frame is not a keyframe slot: start again here
        t.birth_uid = keyframes_[static_cast<std::size_t>(k1)].uid;
        t.birth_px = t.px;
        t.mid_count = 0;
      }
      tracks_[static_cast<std::size_t>(kept++)] = t;
    }
    track_count_ = kept;
    state_ = TrackingState::kTracking;
    localBundleAdjustment(1, out);  // the second keyframe's pose from E is refined too
    const geo::Pose3d& T1 = keyframes_[static_cast<std::size_t>(k1)].T_cw;
    rememberKeyframe(cur);
    last_T_cw_ = T1;
    // The velocity per frame over the initialisation interval (the translation's share is approximate).
    have_velocity_ = false;
    detectNew(cur, k1);
    int with_landmark = 0;
    for (int i = 0; i < track_count_; ++i) with_landmark += tracks_[static_cast<std::size_t>(i)].landmark >= 0 ? 1 : 0;
    keyframes_[static_cast<std::size_t>(k1)].tracked_inliers = with_landmark;
    last_kf_frame_ = frame_index;
    out.keyframe = true;
    out.pose_valid = true;
    out.T_world_camera = T1.inverse();
    out.inliers = with_landmark;
    out.tracked_landmarks = with_landmark;
    out.new_landmarks = lm_count_;
  }

  // Per-frame tracking: robust pose from the prediction against the tracked landmarks, then the keyframe
  // decision and, at a keyframe, the mapping step.
  void trackFrame(const Pyramid& cur, std::int64_t frame_index, StreamFrameResult& out) {
    int n = 0;
    for (int i = 0; i < track_count_; ++i) {
      const Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark < 0) continue;
      p_world_[static_cast<std::size_t>(n)] = landmarks_[static_cast<std::size_t>(t.landmark)].p;
      px_[static_cast<std::size_t>(n)] = t.px;
      index_[static_cast<std::size_t>(n)] = i;
      use_[static_cast<std::size_t>(n)] = 1;
      ++n;
    }
    out.tracked_landmarks = n;
    const auto un = static_cast<std::size_t>(n);
    const std::span<const Eigen::Vector3d> pw(p_world_.data(), un);
    const std::span<const Eigen::Vector2d> px(px_.data(), un);
    const std::span<std::uint8_t> use(use_.data(), un);
    geo::Pose3d T = predictedPose();
    int inliers = 0;
    if (n >= options_.min_tracking_inliers) {
      inliers = robustPose(pw, px, use, options_.min_tracking_inliers, T);
      if (inliers < std::max(options_.min_tracking_inliers, n / 2)) {
        // The motion prior failed (a jump): P3P RANSAC from scratch.
        PnpOptions pnp{options_.pnp_threshold_px, 0.999, 200, options_.min_tracking_inliers};
        pnp.solver = PnpSolver::kP3p;
        auto r = registerPnp(pw, px, K_, pnp, use);
        if (r && r->inliers > inliers) {
          T = r->T_camera_world;
          inliers = r->inliers;
          out.used_fallback = true;
        } else {
          inliers = classify(pw, px, use, T);
        }
      }
    }
    out.inliers = inliers;
    if (inliers < options_.min_tracking_inliers) {
      // Lost: no pose from the tracks (never the last one as if fresh). With relocalisation the map stays and
      // this frame is the first matched against it; without, the map is dropped and the next frame starts a
      // new initialisation from this frame's corners.
      state_ = TrackingState::kLost;
      if (options_.relocalise_frames > 0) {
        relocalising_ = true;
        relocalise_attempts_ = 0;
        track_count_ = 0;
        relocalise(cur, frame_index, out);
        if (state_ == TrackingState::kLost && options_.initialise_while_lost) startInitialisation(cur, frame_index);
        return;
      }
      ++map_id_;
      resetMap();
      state_ = TrackingState::kLost;
      startInitialisation(cur, frame_index);
      return;
    }
    // Outlier tracks lose their landmark and are dropped (a KLT track that drifted off its point).
    for (std::size_t k = 0; k < un; ++k) {
      if (!use[k]) tracks_[static_cast<std::size_t>(index_[k])].landmark = -2;
    }
    compactTracks();
    velocity_ = T * last_T_cw_.inverse();
    have_velocity_ = true;
    last_T_cw_ = T;
    out.pose_valid = true;
    out.T_world_camera = T.inverse();
    const int ref = kf_count_ > 0 ? kf_order_[static_cast<std::size_t>(kf_count_ - 1)] : -1;
    const int ref_inliers = ref >= 0 ? keyframes_[static_cast<std::size_t>(ref)].tracked_inliers : 0;
    const bool need_kf = inliers < options_.keyframe_fraction * ref_inliers || inliers < options_.min_keyframe_inliers ||
                         frame_index - last_kf_frame_ >= options_.max_keyframe_interval;
    if (!need_kf) return;
    mapKeyframe(cur, frame_index, T, out);
  }

  // The pose from prior T against 2D-3D matches: robust (Huber at 2x the inlier threshold), the inliers
  // classified, then, with at least min_inliers of them, a final Huber 1 px pass on those. Returns the inliers
  // (flagged in `use`).
  int robustPose(std::span<const Eigen::Vector3d> pw, std::span<const Eigen::Vector2d> px, std::span<std::uint8_t> use,
                 int min_inliers, geo::Pose3d& T) const {
    refinePose(pw, px, use, K_, RobustLoss<double>{LossKind::kHuber, 2 * options_.pnp_threshold_px}, 10, T);
    int inliers = classify(pw, px, use, T);
    if (inliers >= min_inliers) {
      refinePose(pw, px, use, K_, RobustLoss<double>{LossKind::kHuber, 1.0}, 10, T);
      inliers = classify(pw, px, use, T);
    }
    return inliers;
  }

  int classify(std::span<const Eigen::Vector3d> pw, std::span<const Eigen::Vector2d> px, std::span<std::uint8_t> use,
               const geo::Pose3d& T) const {
    int inliers = 0;
    for (std::size_t i = 0; i < pw.size(); ++i) {
      bool valid = false;
      const Eigen::Vector2d r = reprojectionResidual<double>(K_, T, pw[i], px[i], nullptr, nullptr, &valid);
      use[i] = valid && r.norm() <= options_.pnp_threshold_px ? 1 : 0;
      inliers += use[i];
    }
    return inliers;
  }

  void compactTracks() {
    int kept = 0;
    for (int i = 0; i < track_count_; ++i) {
      const Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark == -2) continue;
      tracks_[static_cast<std::size_t>(kept++)] = t;
    }
    track_count_ = kept;
  }

  void mapKeyframe(const Pyramid& cur, std::int64_t frame_index, const geo::Pose3d& T, StreamFrameResult& out) {
    out.keyframe = true;
    // Room first: the keyframe pool, and enough free landmarks for a full frame of new ones.
    while (kf_count_ >= cap_.max_keyframes ||
           (lm_free_count_ < cap_.max_features && kf_count_ > cap_.window_keyframes + 1)) {
      retireOldest();
      ++out.retired_keyframes;
    }
    const int k = addKeyframe(T, frame_index);
    const Keyframe& kf = keyframes_[static_cast<std::size_t>(k)];
    for (int i = 0; i < track_count_; ++i) {
      Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark >= 0) {
        addObservation(k, t.landmark, t.px);
        continue;
      }
      if (!keyframeAlive(t.birth_kf, t.birth_uid)) {
        t.birth_kf = k;
        t.birth_uid = kf.uid;
        t.birth_px = t.px;
        t.mid_count = 0;
        continue;
      }
      TrackTriangulation tt = triangulateTrack(t, T);
      if (tt.point.status == TriangulationStatus::kSmallAngle) {
        // More parallax at a later keyframe; this one is kept as a middle view (the newest kTrackMidViews).
        if (t.mid_count == kTrackMidViews) {
          for (int m = 1; m < kTrackMidViews; ++m) t.mid[m - 1] = t.mid[m];
          --t.mid_count;
        }
        t.mid[t.mid_count++] = TrackView{t.px, k, kf.uid};
        continue;
      }
      if (tt.point.status == TriangulationStatus::kLargeReprojection) {
        // Maybe only this keyframe's pose from PnP, before the adjustment refines it: tried again after it.
        t.landmark = kRetriangulate;
        continue;
      }
      if (!tt.point.ok()) {
        t.landmark = -2;  // inconsistent track: drop it
        continue;
      }
      addTrackLandmark(t, k, tt, out);
    }
    compactTracks();
    localBundleAdjustment(2, out);
    retriangulate(k, out);
    rememberKeyframe(cur);
    last_T_cw_ = keyframes_[static_cast<std::size_t>(k)].T_cw;
    out.T_world_camera = last_T_cw_.inverse();
    detectNew(cur, k);
    int with_landmark = 0;
    for (int i = 0; i < track_count_; ++i) with_landmark += tracks_[static_cast<std::size_t>(i)].landmark >= 0 ? 1 : 0;
    keyframes_[static_cast<std::size_t>(k)].tracked_inliers = with_landmark;
    last_kf_frame_ = frame_index;
  }

  // What relocalisation needs of the newest keyframe: each tracked landmark's descriptor from its image (the
  // newest appearance is the one a relocalisation moments later most likely sees), the image itself and where
  // its landmarks were in it (to track them from there into a frame after the loss).
  void rememberKeyframe(const Pyramid& cur) {
    kf_saved_ = 0;
    if (!kf_pyr_.copyFrom(cur)) return;  // same sizes by construction
    for (int i = 0; i < track_count_; ++i) {
      const Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark < 0) continue;
      Landmark& l = landmarks_[static_cast<std::size_t>(t.landmark)];
      l.desc = describePatch(cur, t.raw);
      kf_raw_[static_cast<std::size_t>(kf_saved_)] = t.raw;
      kf_landmark_[static_cast<std::size_t>(kf_saved_++)] = t.landmark;
    }
  }

  // One relocalisation attempt, in two steps.
  //  1. A rough pose, when the frame's corners (a grid twice as fine as tracking's) match landmarks of the
  //     newest keyframes (the local window and its fixed observers) by descriptor, each corner among the
  //     landmarks the last tracked pose projects near it, and P3P in RANSAC at twice the tracking threshold
  //     finds >= 12 of them consistent. Descriptor matches are only near their point (a patch descriptor
  //     changes little over a few pixels), so this pose is a prior, not the answer. Without it, the last
  //     tracked pose is the prior.
  //  2. The newest keyframe's landmarks tracked by KLT from that keyframe's image into this frame, each from
  //     its projection under the prior, then the tracking's robust pose refinement; accepted with
  //     relocalise_min_inliers inliers.
  // Accepted, the frame becomes a keyframe of the same map and tracking resumes from its inliers; after
  // relocalise_frames failures the map is dropped and a new one initialises from this frame. Bounded: 4 x
  // max_features corners against the window's landmarks, max_features KLT tracks.
  void relocalise(const Pyramid& cur, std::int64_t frame_index, StreamFrameResult& out) {
    // The last pose, turned about its centre by the rotation prior's product since it.
    geo::Pose3d prior = geo::Pose3d(R_since_pose_, Eigen::Vector3d::Zero()) * last_T_cw_;
    const int matches = matchDescriptors(cur, prior);
    if (matches >= kRoughMinInliers) {
      const auto un = static_cast<std::size_t>(matches);
      PnpOptions pnp{2 * options_.pnp_threshold_px, 0.999, 500, kRoughMinInliers};
      pnp.solver = PnpSolver::kP3p;
      auto r = registerPnp(std::span<const Eigen::Vector3d>(p_world_.data(), un),
                           std::span<const Eigen::Vector2d>(px_.data(), un), K_, pnp, std::span(use_).first(un));
      if (r) prior = r->T_camera_world;
    }
    // Step 2: reloc_corners_ (step 1's corners are no longer needed) now holds the tracked positions (raw),
    // index_ each one's landmark.
    const bool predict = intrinsics_.model == geo::DistortionModel::kNone;
    int n = 0;
    for (int j = 0; j < kf_saved_; ++j) {
      const int lm = kf_landmark_[static_cast<std::size_t>(j)];
      const Landmark& l = landmarks_[static_cast<std::size_t>(lm)];
      if (!l.used) continue;
      Eigen::Vector2f pos = kf_raw_[static_cast<std::size_t>(j)];
      if (predict) {
        Eigen::Vector2d u;
        if (!K_.project(prior * l.p, u)) continue;
        pos = u.cast<float>();
      }
      if (!trackPoint(kf_pyr_, cur, kf_raw_[static_cast<std::size_t>(j)], pos, options_.klt)) continue;
      const auto un = static_cast<std::size_t>(n++);
      p_world_[un] = l.p;
      px_[un] = undistort(pos);
      reloc_corners_[un] = pos;
      index_[un] = lm;
      use_[un] = 1;
    }
    out.tracked_landmarks = n;
    const auto un = static_cast<std::size_t>(n);
    const std::span<const Eigen::Vector3d> pw(p_world_.data(), un);
    const std::span<const Eigen::Vector2d> px(px_.data(), un);
    const std::span<std::uint8_t> use(use_.data(), un);
    geo::Pose3d T = prior;
    const int min_inliers = options_.relocalise_min_inliers;
    const int inliers = n >= min_inliers ? robustPose(pw, px, use, min_inliers, T) : 0;
    out.inliers = inliers;
    if (inliers < options_.relocalise_min_inliers) {
      if (++relocalise_attempts_ < options_.relocalise_frames) return;  // still lost, the map kept for the next frame
      relocalising_ = false;
      ++map_id_;
      resetMap();
      startInitialisation(cur, frame_index);
      return;
    }
    // Tracks resume from the inliers.
    track_count_ = 0;
    for (int m = 0; m < n; ++m) {
      const auto um = static_cast<std::size_t>(m);
      if (!use_[um]) continue;
      Track& t = tracks_[static_cast<std::size_t>(track_count_++)];
      t = Track{};
      t.raw = reloc_corners_[um];
      t.px = px_[um];
      t.birth_px = t.px;
      t.landmark = index_[um];
      t.gray = grayAt(cur, t.raw);
    }
    relocalising_ = false;
    state_ = TrackingState::kTracking;
    have_velocity_ = false;
    out.relocalised = true;
    out.pose_valid = true;
    mapKeyframe(cur, frame_index, T, out);
  }

  // Step 1's matches: corners of this frame to landmarks of the newest keyframes, by descriptor, each corner
  // among the landmarks `prior` projects within relocalise_search_fraction of the width of it; kept within
  // relocalise_max_distance bits and under 0.8x the second best. Writes p_world_, px_; returns the count.
  int matchDescriptors(const Pyramid& cur, const geo::Pose3d& prior) {
    CornerOptions co = options_.corners;
    co.grid_cols *= 2;
    co.grid_rows *= 2;
    const int nc = detectCorners(cur, co, reloc_occupied_, std::span(reloc_corners_));
    for (int c = 0; c < nc; ++c) {
      const auto uc = static_cast<std::size_t>(c);
      corner_desc_[uc] = describePatch(cur, reloc_corners_[uc]);
      reloc_px_[uc] = undistort(reloc_corners_[uc]);
      match_best_[uc] = match_second_[uc] = kPatchDescriptorBits + 1;
      match_landmark_[uc] = -1;
    }
    const double gate_px = options_.relocalise_search_fraction * cap_.width_px;
    const double gate2 = gate_px * gate_px;
    const std::uint32_t stamp = ++mark_stamp_;
    const int first = std::max(0, kf_count_ - cap_.window_keyframes - cap_.max_fixed_keyframes);
    for (int i = first; i < kf_count_; ++i) {
      const int slot = kf_order_[static_cast<std::size_t>(i)];
      const Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
      for (int o = 0; o < k.obs_count; ++o) {
        const Observation& ob = obs_[obsIndex(slot, o)];
        if (!ob.enabled) continue;
        Landmark& l = landmarks_[static_cast<std::size_t>(ob.landmark)];
        if (l.mark == stamp) continue;
        l.mark = stamp;
        Eigen::Vector2d u;
        if (!K_.project(prior * l.p, u)) continue;
        for (int c = 0; c < nc; ++c) {
          const auto uc = static_cast<std::size_t>(c);
          if ((reloc_px_[uc] - u).squaredNorm() > gate2) continue;
          const int d = hammingDistance(l.desc, corner_desc_[uc]);
          if (d < match_best_[uc]) {
            match_second_[uc] = match_best_[uc];
            match_best_[uc] = d;
            match_landmark_[uc] = ob.landmark;
          } else if (d < match_second_[uc]) {
            match_second_[uc] = d;
          }
        }
      }
    }
    int n = 0;
    for (int c = 0; c < nc; ++c) {
      const auto uc = static_cast<std::size_t>(c);
      if (match_landmark_[uc] < 0 || match_best_[uc] > options_.relocalise_max_distance ||
          10 * match_best_[uc] >= 8 * match_second_[uc]) {
        continue;
      }
      const auto un = static_cast<std::size_t>(n++);
      p_world_[un] = landmarks_[static_cast<std::size_t>(match_landmark_[uc])].p;
      px_[un] = reloc_px_[uc];
    }
    return n;
  }

  /// A track's triangulation from its birth keyframe, its middle views still in the map and the pose T of
  /// the keyframe being added (where the track is at t.px).
  struct TrackTriangulation {
    TriangulatedPoint<double> point;
    bool with_mids = false;  ///< the middle views are consistent with it (else the two ends alone)
  };
  [[nodiscard]] TrackTriangulation triangulateTrack(const Track& t, const geo::Pose3d& T) {
    const Keyframe& b = keyframes_[static_cast<std::size_t>(t.birth_kf)];
    std::size_t nv = 0;
    tri_views_[nv++] = {b.T_cw, K_, t.birth_px};
    for (int m = 0; m < t.mid_count; ++m) {
      if (keyframeAlive(t.mid[m].kf, t.mid[m].uid)) {
        tri_views_[nv++] = {keyframes_[static_cast<std::size_t>(t.mid[m].kf)].T_cw, K_, t.mid[m].px};
      }
    }
    tri_views_[nv++] = {T, K_, t.px};
    TrackTriangulation out{triangulateDlt<double>(std::span(tri_views_).first(nv), options_.gates), nv > 2};
    if (out.with_mids && out.point.status == TriangulationStatus::kLargeReprojection) {
      // One bad middle view (a KLT slip since corrected) must not cost the track: the two ends alone.
      const TriangulationView<double> ends[2] = {tri_views_[0], tri_views_[nv - 1]};
      out.point = triangulateDlt<double>(ends, options_.gates);
      out.with_mids = false;
    }
    return out;
  }

  /// The track's landmark from its triangulation, observed at its birth keyframe, its middle views (when they
  /// agreed) and keyframe k. Dropped when the birth keyframe's observations or the landmark pool are full.
  void addTrackLandmark(Track& t, int k, const TrackTriangulation& tt, StreamFrameResult& out) {
    if (keyframes_[static_cast<std::size_t>(t.birth_kf)].obs_count >= cap_.max_features) {
      t.landmark = -2;
      return;
    }
    const int lm = newLandmark(tt.point.p_world, t.gray);
    if (lm < 0) {
      t.landmark = -1;
      return;
    }
    addObservation(t.birth_kf, lm, t.birth_px);
    if (tt.with_mids) {
      for (int m = 0; m < t.mid_count; ++m) {
        if (keyframeAlive(t.mid[m].kf, t.mid[m].uid)) addObservation(t.mid[m].kf, lm, t.mid[m].px);
      }
    }
    addObservation(k, lm, t.px);
    t.landmark = lm;
    t.mid_count = 0;
    ++out.new_landmarks;
    out.multiview_landmarks += tt.with_mids ? 1 : 0;
  }

  // Re-triangulation after the local adjustment: the tracks whose rays missed each other by more than the
  // gate with keyframe k's PnP pose are tried again with the adjusted poses (COLMAP re-triangulates after
  // each adjustment the same way); those that still miss are dropped as inconsistent.
  void retriangulate(int k, StreamFrameResult& out) {
    const geo::Pose3d T = keyframes_[static_cast<std::size_t>(k)].T_cw;
    for (int i = 0; i < track_count_; ++i) {
      Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark != kRetriangulate) continue;
      const TrackTriangulation tt = triangulateTrack(t, T);
      if (!tt.point.ok()) {
        t.landmark = -2;
        continue;
      }
      addTrackLandmark(t, k, tt, out);
      out.retriangulated_landmarks += t.landmark >= 0 ? 1 : 0;
    }
    compactTracks();
  }

  [[nodiscard]] bool keyframeAlive(int slot, std::uint32_t uid) const {
    return slot >= 0 && keyframes_[static_cast<std::size_t>(slot)].used && keyframes_[static_cast<std::size_t>(slot)].uid == uid;
  }

  int addKeyframe(const geo::Pose3d& T_cw, std::int64_t frame_index) {
    const int slot = kf_free_[static_cast<std::size_t>(--kf_free_count_)];
    Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
    k = Keyframe{};
    k.used = true;
    k.T_cw = T_cw;
    k.frame_index = frame_index;
    k.uid = ++next_uid_;
    kf_order_[static_cast<std::size_t>(kf_count_++)] = slot;
    return slot;
  }

  int newLandmark(const Eigen::Vector3d& p, std::uint8_t gray) {
    if (lm_free_count_ == 0) return -1;
    const int i = lm_free_[static_cast<std::size_t>(--lm_free_count_)];
    Landmark& l = landmarks_[static_cast<std::size_t>(i)];
    l = Landmark{};
    l.used = true;
    l.p = p;
    l.gray = gray;
    ++lm_count_;
    return i;
  }

  void freeLandmark(int i) {
    landmarks_[static_cast<std::size_t>(i)].used = false;
    lm_free_[static_cast<std::size_t>(lm_free_count_++)] = i;
    --lm_count_;
  }

  void addObservation(int slot, int lm, const Eigen::Vector2d& px) {
    Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
    if (k.obs_count >= cap_.max_features) return;
    Observation& o = obs_[obsIndex(slot, k.obs_count++)];
    o.px = px;
    o.landmark = lm;
    o.enabled = true;
    ++landmarks_[static_cast<std::size_t>(lm)].n_obs;
  }

  // The oldest keyframe leaves the map with the landmarks no other keyframe sees; tracks of those end.
  void retireOldest() {
    const int slot = kf_order_[0];
    Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
    for (int o = 0; o < k.obs_count; ++o) {
      Observation& ob = obs_[obsIndex(slot, o)];
      if (!ob.enabled) continue;
      ob.enabled = false;
      Landmark& l = landmarks_[static_cast<std::size_t>(ob.landmark)];
      if (--l.n_obs <= 0 && l.used) freeLandmark(ob.landmark);
    }
    k.used = false;
    kf_free_[static_cast<std::size_t>(kf_free_count_++)] = slot;
    for (int i = 1; i < kf_count_; ++i) kf_order_[static_cast<std::size_t>(i - 1)] = kf_order_[static_cast<std::size_t>(i)];
    --kf_count_;
    for (int i = 0; i < track_count_; ++i) {
      Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark >= 0 && !landmarks_[static_cast<std::size_t>(t.landmark)].used) t.landmark = -2;
    }
    compactTracks();
  }

  // Local BA: the newest window_keyframes keyframes variable, their landmarks, and up to max_fixed_keyframes
  // older keyframes that see those landmarks held fixed (newest first). With fewer than `min_fixed` of those,
  // the window's oldest make up the difference: two fixed cameras hold the gauge and the monocular scale.
  void localBundleAdjustment(int min_fixed, StreamFrameResult& out) {
    ba_.clear();
    const std::uint32_t stamp = ++ba_stamp_;
    const int first_var = std::max(0, kf_count_ - cap_.window_keyframes);
    int n_obs = 0;
    // Points of the window.
    int n_points = 0;
    for (int i = first_var; i < kf_count_; ++i) {
      const int slot = kf_order_[static_cast<std::size_t>(i)];
      const Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
      for (int o = 0; o < k.obs_count; ++o) {
        const Observation& ob = obs_[obsIndex(slot, o)];
        if (!ob.enabled) continue;
        Landmark& l = landmarks_[static_cast<std::size_t>(ob.landmark)];
        if (l.ba_stamp == stamp) continue;
        auto p = ba_.addPoint(l.p.template cast<BaS>());
        if (!p) { l.ba_index = -1; l.ba_stamp = stamp; continue; }
        l.ba_stamp = stamp;
        l.ba_index = *p;
        ba_point_lm_[static_cast<std::size_t>(*p)] = ob.landmark;
        ++n_points;
      }
    }
    // Fixed observers outside the window, newest first.
    int fixed_outside = 0;
    for (int i = first_var - 1; i >= 0 && fixed_outside < cap_.max_fixed_keyframes; --i) {
      const int slot = kf_order_[static_cast<std::size_t>(i)];
      Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
      bool sees = false;
      for (int o = 0; o < k.obs_count && !sees; ++o) {
        const Observation& ob = obs_[obsIndex(slot, o)];
        sees = ob.enabled && landmarks_[static_cast<std::size_t>(ob.landmark)].ba_stamp == stamp &&
               landmarks_[static_cast<std::size_t>(ob.landmark)].ba_index >= 0;
      }
      if (!sees) continue;
      addBaCamera(slot, true, stamp, n_obs);
      ++fixed_outside;
    }
    for (int i = first_var; i < kf_count_; ++i) {
      const bool fix = i - first_var < std::max(0, min_fixed - fixed_outside);
      addBaCamera(kf_order_[static_cast<std::size_t>(i)], fix, stamp, n_obs);
    }
    out.ba_observations = n_obs;
    if (n_points == 0) return;
    BaOptions<BaS> o;
    o.max_iterations = options_.ba_iterations;
    o.loss = RobustLoss<BaS>{LossKind::kHuber, static_cast<BaS>(options_.ba_huber_px)};
    auto summary = ba_.solve(o);
    if (!summary) return;
    for (int c = 0; c < ba_.cameraCount(); ++c) {
      if (!ba_.cameraFixed(c)) keyframes_[static_cast<std::size_t>(ba_cam_kf_[static_cast<std::size_t>(c)])].T_cw = ba_.pose(c).template cast<double>();
    }
    for (int p = 0; p < ba_.pointCount(); ++p) {
      landmarks_[static_cast<std::size_t>(ba_point_lm_[static_cast<std::size_t>(p)])].p = ba_.point(p).template cast<double>();
    }
    // Outliers: keyframe observations beyond outlier_px are dropped; a landmark nobody sees any more is freed.
    for (int b = 0; b < ba_.observationCount(); ++b) {
      bool valid = false;
      const Eigen::Vector2d r = ba_.residualPx(b, &valid).template cast<double>();
      if (valid && r.norm() <= options_.outlier_px) continue;
      Observation& ob = obs_[obsIndex(ba_obs_kf_[static_cast<std::size_t>(b)], ba_obs_slot_[static_cast<std::size_t>(b)])];
      if (!ob.enabled) continue;
      ob.enabled = false;
      Landmark& l = landmarks_[static_cast<std::size_t>(ob.landmark)];
      if (--l.n_obs <= 0 && l.used) freeLandmark(ob.landmark);
    }
    for (int i = 0; i < track_count_; ++i) {
      Track& t = tracks_[static_cast<std::size_t>(i)];
      if (t.landmark >= 0 && !landmarks_[static_cast<std::size_t>(t.landmark)].used) t.landmark = -2;
    }
    compactTracks();
  }

  void addBaCamera(int slot, bool fixed, std::uint32_t stamp, int& n_obs) {
    Keyframe& k = keyframes_[static_cast<std::size_t>(slot)];
    auto c = ba_.addCamera(k.T_cw.template cast<BaS>(), K_.template cast<BaS>(), fixed);
    if (!c) return;
    ba_cam_kf_[static_cast<std::size_t>(*c)] = slot;
    for (int o = 0; o < k.obs_count; ++o) {
      const Observation& ob = obs_[obsIndex(slot, o)];
      if (!ob.enabled) continue;
      const Landmark& l = landmarks_[static_cast<std::size_t>(ob.landmark)];
      if (l.ba_stamp != stamp || l.ba_index < 0) continue;
      auto id = ba_.addObservation(*c, l.ba_index, ob.px.template cast<BaS>());
      if (!id) continue;
      ba_obs_kf_[static_cast<std::size_t>(*id)] = slot;
      ba_obs_slot_[static_cast<std::size_t>(*id)] = o;
      ++n_obs;
    }
  }

  StreamCapacity cap_{};
  StreamOptions options_{};
  geo::CameraIntrinsics intrinsics_{};
  Pinhole<double> K_{};
  Pyramid pyr_[2];
  Pyramid kf_pyr_;                          ///< the newest keyframe's image (relocalisation tracks from it)
  std::vector<Eigen::Vector2f> kf_raw_;     ///< where its tracked landmarks were in it
  std::vector<int> kf_landmark_;
  int kf_saved_ = 0;
  int cur_ = 0;
  bool have_prev_ = false;

  std::vector<Track> tracks_;
  int track_count_ = 0;
  std::vector<Keyframe> keyframes_;
  std::vector<int> kf_order_;  ///< slots, oldest first
  int kf_count_ = 0;
  std::vector<int> kf_free_;
  int kf_free_count_ = 0;
  std::vector<Observation> obs_;
  std::vector<Landmark> landmarks_;
  int lm_count_ = 0;
  std::vector<int> lm_free_;
  int lm_free_count_ = 0;
  std::uint32_t next_uid_ = 0;
  std::uint32_t ba_stamp_ = 0;

  // Per-frame scratch, max_features long.
  std::vector<Eigen::Vector2f> corners_;
  std::vector<std::uint8_t> occupied_;
  std::vector<Eigen::Vector3d> p_world_;
  std::vector<Eigen::Vector2d> px_, px2_;
  std::vector<std::uint8_t> use_, accepted_;
  std::vector<int> index_;
  std::vector<double> scratch_d_;
  // Relocalisation's scratch, 4 x max_features long (the finer grid's corners).
  std::vector<std::uint8_t> reloc_occupied_;
  std::vector<Eigen::Vector2f> reloc_corners_;
  std::vector<Eigen::Vector2d> reloc_px_;
  std::vector<PatchDescriptor> corner_desc_;
  std::vector<int> match_best_, match_second_, match_landmark_;
  std::array<TriangulationView<double>, kTrackMidViews + 2> tri_views_{};

  BundleAdjuster<BaS> ba_;
  std::vector<int> ba_obs_kf_, ba_obs_slot_, ba_point_lm_, ba_cam_kf_;

  TrackingState state_ = TrackingState::kInitialising;
  std::int64_t init_frame_ = 0;
  std::int64_t last_kf_frame_ = 0;
  geo::Pose3d last_T_cw_;
  geo::Pose3d velocity_;
  bool have_velocity_ = false;
  bool has_rotation_prior_ = false;  ///< this frame uses process()'s R_cur_prev (given, trusted, checkable)
  Eigen::Matrix3d R_prior_ = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d R_since_pose_ = Eigen::Matrix3d::Identity();  ///< the used priors' product since last_T_cw_'s frame
  // The prior's check (checkPrior): the given priors' product since the last pose, whether there was one and every
  // frame since had a prior, the last pose's map; whether the prior is trusted and confirmed, and the close
  // agreements in a row.
  Eigen::Matrix3d prior_since_pose_ = Eigen::Matrix3d::Identity();
  bool prior_chain_ = false;
  int pose_map_id_ = 0;
  bool prior_trusted_ = true;
  bool prior_confirmed_ = false;
  int prior_agreements_ = 0;
  int map_id_ = 0;
  bool relocalising_ = false;  ///< lost, the map kept: frames are matched against it
  int relocalise_attempts_ = 0;  ///< since the loss
  std::uint32_t mark_stamp_ = 0;
};

/// The mapper of this build (float bundle adjustment on the ARM targets).
using StreamMapper = BasicStreamMapper<StreamBaScalar>;

/// The largest keyframe and landmark pools whose arena fits `budget_bytes` (a board's memory for this camera's
/// map): max_keyframes from the smallest the window allows up, max_landmarks = landmarks_per_keyframe x that
/// (the defaults' 8192 / 64), every other size as in `cap`. kInvalidConfig, naming the smallest arena, when even
/// that does not fit.
template <class BaS = StreamBaScalar>
[[nodiscard]] Expected<StreamCapacity> capacityForArenaBudget(StreamCapacity cap, std::size_t budget_bytes,
                                                              const StreamOptions& options = {},
                                                              int landmarks_per_keyframe = 128) {
  const auto sized = [&](int keyframes) {
    StreamCapacity c = cap;
    c.max_keyframes = keyframes;
    c.max_landmarks = std::max(cap.max_features, keyframes * landmarks_per_keyframe);
    return c;
  };
  int lo = std::max(3, cap.window_keyframes + 1);
  const std::size_t smallest = BasicStreamMapper<BaS>::arenaBytesFor(sized(lo), options);
  if (smallest > budget_bytes) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "sfm arena budget too small for the local window",
                                     "%zu bytes given, %zu needed for %d keyframes of %d features at %dx%d",
                                     budget_bytes, smallest, lo, cap.max_features, cap.width_px, cap.height_px));
  }
  int hi = 1 << 16;  // 65536 keyframes: far beyond any coprocessor's memory
  if (BasicStreamMapper<BaS>::arenaBytesFor(sized(hi), options) <= budget_bytes) return sized(hi);
  while (hi - lo > 1) {  // the arena grows with the keyframe count: the last count that fits
    const int mid = lo + (hi - lo) / 2;
    (BasicStreamMapper<BaS>::arenaBytesFor(sized(mid), options) <= budget_bytes ? lo : hi) = mid;
  }
  return sized(lo);
}

}  // namespace fovea::sfm::stream
