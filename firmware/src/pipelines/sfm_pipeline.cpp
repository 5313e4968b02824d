// The "sfm" FramePipeline: gray (or BGR, or the luma plane of YUV) frames in, one StreamFrameResult out.
#include "pipelines/sfm_pipeline.hpp"

#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <new>
#include <numbers>
#include <type_traits>
#include <vector>

#include "fovea/algo/geometry/units.hpp"
#include "fovea/algo/sfm/stream/field_fit.hpp"
#include "fovea/algo/sfm/stream/gyro_prior.hpp"
#include "fovea/algo/sfm/stream/stream_mapper.hpp"
#include "fovea/hal/recording.hpp"
#include "fovea/hal/sfm_io.hpp"
#include "pipelines/nt4_transform.hpp"
#include "pipelines/pipeline_options.hpp"

namespace fovea::fw {
namespace {

using sfm::stream::FieldFit;
using sfm::stream::FieldFitOptions;
using sfm::stream::FieldFitter;
using sfm::stream::StreamCapacity;
using sfm::stream::StreamFrameResult;
using sfm::stream::StreamMapper;
using sfm::stream::StreamOptions;
using sfm::stream::TrackingState;

struct FramePose {
  std::int64_t position = 0;
  int map_id = 0;
  geo::Pose3d T_world_camera;
};

/// One frame's result as a trivially copyable record (the daemon's snapshot), and its JSON (docs/RESULTS.md).
struct SfmSnapshot {
  TrackingState state = TrackingState::kInitialising;
  bool keyframe = false, pose_valid = false, fallback = false, relocalised = false;
  sfm::stream::PriorUse gyro_use = sfm::stream::PriorUse::kNone;
  bool gyro_checked = false;
  double gyro_error_deg = 0;
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // T_map_camera, row-major rotation
  double t[3] = {0, 0, 0};
  bool metric = false;                          // the map -> field fit in use holds (field_fit.hpp rules)
  double Rf[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // T_field_camera (valid when metric and pose_valid)
  double tf[3] = {0, 0, 0};
  int fit_pairs = 0, fit_inliers = 0;
  double fit_residual_m = 0, fit_residual_deg = 0, fit_spread_m = 0, fit_scale = 0, fit_scale_error = 0;
  int map_id = 0, keyframes = 0, landmarks = 0, tracks = 0, tracked_landmarks = 0, inliers = 0, new_landmarks = 0,
      retired_keyframes = 0;
};
static_assert(std::is_trivially_copyable_v<SfmSnapshot>);
static_assert(alignof(SfmSnapshot) <= alignof(std::max_align_t));

/// `fit`: the fit in use when metric, else the newest attempt (its numbers say why the map is not metric yet).
SfmSnapshot toSnapshot(const StreamFrameResult& r, const FieldFit& fit) {
  SfmSnapshot s;
  s.state = r.state;
  s.keyframe = r.keyframe;
  s.pose_valid = r.pose_valid;
  s.fallback = r.used_fallback;
  s.relocalised = r.relocalised;
  s.gyro_use = r.rotation_prior_use;
  s.gyro_checked = r.rotation_prior_checked;
  s.gyro_error_deg = r.rotation_prior_error_rad * geo::kDegPerRad;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) s.R[3 * i + j] = r.T_world_camera.R(i, j);
    s.t[i] = r.T_world_camera.t(i);
  }
  s.metric = fit.metric;
  if (fit.metric && r.pose_valid) {
    const geo::Pose3d T_field_camera = fit.apply(r.T_world_camera);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) s.Rf[3 * i + j] = T_field_camera.R(i, j);
      s.tf[i] = T_field_camera.t(i);
    }
  }
  s.fit_pairs = fit.pairs;
  s.fit_inliers = fit.inliers;
  s.fit_residual_m = fit.residual_m;
  s.fit_residual_deg = fit.residual_deg;
  s.fit_spread_m = fit.spread_m;
  s.fit_scale_error = fit.inliers > 0 ? fit.scale_error : 0.0;
  s.fit_scale = fit.inliers > 0 ? fit.map_to_field.scale : 0.0;
  s.map_id = r.map_id;
  s.keyframes = r.keyframes;
  s.landmarks = r.landmarks;
  s.tracks = r.tracks;
  s.tracked_landmarks = r.tracked_landmarks;
  s.inliers = r.inliers;
  s.new_landmarks = r.new_landmarks;
  s.retired_keyframes = r.retired_keyframes;
  return s;
}

void snapshotToJson(const SfmSnapshot& r, nlohmann::json& out) {
  out = nlohmann::json::object();
  out["state"] = sfm::stream::trackingStateName(r.state);
  out["keyframe"] = r.keyframe;
  if (r.pose_valid) {
    Eigen::Matrix3d R;
    R << r.R[0], r.R[1], r.R[2], r.R[3], r.R[4], r.R[5], r.R[6], r.R[7], r.R[8];
    out["T_map_camera"] = hal::poseToJson(geo::Pose3d(R, Eigen::Vector3d(r.t[0], r.t[1], r.t[2])));
  } else {
    out["T_map_camera"] = nullptr;
  }
  out["scale"] = r.metric ? "metric" : "arbitrary";
  if (r.metric && r.pose_valid) {
    Eigen::Matrix3d R;
    R << r.Rf[0], r.Rf[1], r.Rf[2], r.Rf[3], r.Rf[4], r.Rf[5], r.Rf[6], r.Rf[7], r.Rf[8];
    out["T_field_camera"] = hal::poseToJson(geo::Pose3d(R, Eigen::Vector3d(r.tf[0], r.tf[1], r.tf[2])));
  } else {
    out["T_field_camera"] = nullptr;
  }
  out["field_fit"] = {{"pairs", r.fit_pairs},
                      {"inliers", r.fit_inliers},
                      {"residual_m", r.fit_residual_m},
                      {"residual_deg", r.fit_residual_deg},
                      {"spread_m", r.fit_spread_m},
                      {"scale_error", r.fit_scale_error},
                      {"scale", r.fit_scale}};
  out["map_id"] = r.map_id;
  out["keyframes"] = r.keyframes;
  out["landmarks"] = r.landmarks;
  out["tracks"] = r.tracks;
  out["tracked_landmarks"] = r.tracked_landmarks;
  out["inliers"] = r.inliers;
  out["new_landmarks"] = r.new_landmarks;
  out["retired_keyframes"] = r.retired_keyframes;
  out["fallback"] = r.fallback;
  out["relocalised"] = r.relocalised;
  out["gyro"] = r.gyro_use == sfm::stream::PriorUse::kUsed;
  out["gyro_state"] = sfm::stream::priorUseName(r.gyro_use);
  if (r.gyro_checked) {
    out["gyro_error_deg"] = r.gyro_error_deg;
  } else {
    out["gyro_error_deg"] = nullptr;
  }
}

/// How the map is put into the field frame (docs/SFM.md "Scale and frame").
struct FieldSetup {
  bool enabled = true;
  FieldFitter fitter;
  geo::Pose3d T_robot_camera;
  std::int64_t pair_max_dt_us = 2000;  ///< a robot pose pairs with this camera's frame captured this close to it
};

/// The robot's gyro heading as the mapper's rotation prior (docs/SFM.md "Streaming: the gyro's rotation prior").
struct GyroSetup {
  bool enabled = true;
  sfm::stream::GyroTurns turns;  ///< its max age: a heading sample further than this from the capture is not used
};

class SfmPipeline final : public FramePipeline {
 public:
  SfmPipeline(StreamMapper mapper, geo::CameraIntrinsics intrinsics, int record_frames, FieldSetup field,
              GyroSetup gyro)
      : mapper_(std::move(mapper)), intrinsics_(intrinsics), field_(std::move(field)), gyro_(gyro) {
    const auto& c = mapper_.capacity();
    gray_.assign(static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px), 0);
    trajectory_.reserve(static_cast<std::size_t>(std::max(0, record_frames)));
  }

  [[nodiscard]] std::string_view name() const override { return "sfm"; }

  [[nodiscard]] Status process(const hal::Frame& frame) override {
    const PlaneSet& planes = frame.planes;
    GrayView gray;
    switch (planes.format) {
      case PixelFormat::kGray8:
      case PixelFormat::kNv12:
      case PixelFormat::kI420:
        gray = planes.planes[0];  // the luma plane
        break;
      case PixelFormat::kBgr8: {
        const GrayView plane = planes.planes[0];
        if (plane.empty() || plane.width() != 3 * planes.width_px) {
          return std::unexpected(makeError(Errc::kBadInput, "BGR frame plane does not hold 3 bytes per pixel",
                                           "plane %d bytes wide for %d pixels", plane.width(), planes.width_px));
        }
        if (planes.width_px != mapper_.capacity().width_px || planes.height_px != mapper_.capacity().height_px) {
          return std::unexpected(makeError(Errc::kBadInput, "frame size differs from the calibration's",
                                           "%dx%d, expected %dx%d", planes.width_px, planes.height_px,
                                           mapper_.capacity().width_px, mapper_.capacity().height_px));
        }
        // Integer luma (BT.601 weights), into the buffer taken at start-up.
        for (int y = 0; y < planes.height_px; ++y) {
          const std::uint8_t* src = plane.row(y);
          std::uint8_t* dst = gray_.data() + static_cast<std::ptrdiff_t>(y) * planes.width_px;
          for (int x = 0; x < planes.width_px; ++x) {
            dst[x] = static_cast<std::uint8_t>((29 * src[3 * x] + 150 * src[3 * x + 1] + 77 * src[3 * x + 2] + 128) >> 8);
          }
        }
        gray = GrayView(gray_.data(), planes.width_px, planes.height_px);
        break;
      }
      default:
        return std::unexpected(makeError(Errc::kUnsupported, "the sfm pipeline needs gray, BGR, NV12 or I420 frames",
                                         "pixel format %d", static_cast<int>(planes.format)));
    }
    // The mapper counts frames by this index (its keyframe interval, its initialisation retries). A recording
    // gives each frame's index in it; a live camera gives -1 on every frame, so there it is the count of frames
    // this pipeline has seen (not the driver's sequence, which restarts when a camera is reopened).
    const std::int64_t position = frame.info.source_index >= 0 ? frame.info.source_index : frames_;
    // The gyro's turn since the previous frame, when both frames had a fresh heading (a sample without a time
    // cannot say how fresh it is: a stale value would read as "not turning").
    Eigen::Matrix3d R_cur_prev;
    const bool turn_known = gyro_.enabled && gyro_.turns.next(field_.T_robot_camera.R, frame.info.capture_us,
                                                              robot_.has_yaw && robot_.yaw_time_known, robot_.yaw_rad,
                                                              robot_.yaw_sample_us, R_cur_prev);
    FOVEA_TRY(mapper_.process(gray, position, result_, turn_known ? &R_cur_prev : nullptr));
    updateField(frame.info.capture_us);
    ++frames_;
    if (in_use_.metric && result_.pose_valid) ++metric_frames_;
    if (result_.state == TrackingState::kLost) ++lost_frames_;
    if (result_.relocalised) ++relocalisations_;
    if (result_.rotation_prior_use == sfm::stream::PriorUse::kUsed) ++gyro_frames_;
    if (result_.rotation_prior_use == sfm::stream::PriorUse::kDistrusted) ++gyro_distrusted_frames_;
    if (result_.rotation_prior_use == sfm::stream::PriorUse::kUnchecked) ++gyro_unchecked_frames_;
    if (result_.pose_valid) {
      ++tracked_frames_;
      if (trajectory_.size() < trajectory_.capacity()) {
        trajectory_.push_back(FramePose{position, result_.map_id, result_.T_world_camera});
      }
    }
    return {};
  }

  void resultJson(nlohmann::json& out) const override { snapshotToJson(toSnapshot(result_, reported()), out); }

  // NT4's sfm_state and sfm_map_points (docs/NT4.md): -1 stays for a camera that runs no sfm pipeline.
  void fillPublished(nt4::CameraSnapshot& out) const override {
    switch (result_.state) {
      case TrackingState::kInitialising: out.sfm_state = 0; break;
      case TrackingState::kTracking: out.sfm_state = 1; break;
      case TrackingState::kLost: out.sfm_state = 2; break;
    }
    out.sfm_map_points = result_.landmarks;
    // The robot pose from the map once it is in the field frame: between tag sightings the map still tracks.
    out.has_sfm_pose = in_use_.metric && result_.pose_valid;
    if (out.has_sfm_pose) {
      out.T_field_robot_sfm = transform3(in_use_.apply(result_.T_world_camera) * field_.T_robot_camera.inverse());
    }
  }

  // The robot pose the daemon (or replay) shares before each frame: usually the tag pipeline's pose of this
  // camera's previous frame, paired in process() with the map pose of the frame of the same capture time.
  void setRobotInputs(const RobotInputs& inputs) override { robot_ = inputs; }

  // The daemon carries results across threads as byte copies: a plain struct (no Eigen, no pointers).
  [[nodiscard]] std::size_t snapshotBytes() const override { return sizeof(SfmSnapshot); }
  void snapshot(void* dst) const override { ::new (dst) SfmSnapshot(toSnapshot(result_, reported())); }
  void snapshotJson(const void* src, nlohmann::json& out) const override {
    snapshotToJson(*std::launder(static_cast<const SfmSnapshot*>(src)), out);
  }

  void configJson(nlohmann::json& out) const override {
    const StreamCapacity& c = mapper_.capacity();
    const StreamOptions& o = mapper_.options();
    out = nlohmann::json::object();
    out["width_px"] = c.width_px;
    out["height_px"] = c.height_px;
    out["max_keyframes"] = c.max_keyframes;
    out["max_landmarks"] = c.max_landmarks;
    out["max_features"] = c.max_features;
    out["window_keyframes"] = c.window_keyframes;
    out["max_fixed_keyframes"] = c.max_fixed_keyframes;
    out["pyramid_levels"] = c.pyramid_levels;
    out["grid_cols"] = o.corners.grid_cols;
    out["grid_rows"] = o.corners.grid_rows;
    out["keyframe_fraction"] = o.keyframe_fraction;
    out["max_keyframe_interval"] = o.max_keyframe_interval;
    out["relocalise_frames"] = o.relocalise_frames;
    out["initialise_while_lost"] = o.initialise_while_lost;
    out["klt_min_eigen"] = o.klt.min_eigen;
    out["klt_fb_px"] = o.klt_fb_px;
    out["klt_skip_flat_coarse"] = o.klt.skip_flat_coarse_levels;
    out["gyro"] = gyro_.enabled;
    out["gyro_max_age_ms"] = static_cast<double>(gyro_.turns.maxAgeUs()) / 1e3;
    out["gyro_max_rate_deg_s"] = gyro_.turns.maxRateRadPerS() * geo::kDegPerRad;
    out["gyro_check_deg"] = o.prior_check_deg;
    out["gyro_check_fraction"] = o.prior_check_fraction;
    out["gyro_retrust_checks"] = o.prior_retrust_checks;
    out["gyro_retrust_min_turn_deg"] = o.prior_retrust_min_turn_deg;
    out["record_frames"] = trajectory_.capacity();
    out["arena_bytes"] = mapper_.arenaBytes() + field_.fitter.arenaBytes();
    out["ba_scalar"] = std::is_same_v<sfm::stream::StreamBaScalar, float> ? "float" : "double";
    const FieldFitOptions& f = field_.fitter.options();
    out["field_fit"] = {{"enabled", field_.enabled},
                        {"pairs", f.max_pairs},
                        {"min_inliers", f.min_inliers},
                        {"min_inlier_fraction", f.min_inlier_fraction},
                        {"inlier_m", f.inlier_m},
                        {"inlier_deg", f.inlier_deg},
                        {"max_residual_m", f.max_residual_m},
                        {"max_residual_deg", f.max_residual_deg},
                        {"min_spread_m", f.min_spread_m},
                        {"max_scale_error", f.max_scale_error},
                        {"pair_max_dt_us", field_.pair_max_dt_us}};
    out["T_robot_camera"] = hal::poseToJson(field_.T_robot_camera);
    out["scale"] = field_.enabled ? "field_fit" : "arbitrary";  // "field_fit": each result says which it is
  }

  [[nodiscard]] const StreamMapper& mapper() const { return mapper_; }
  [[nodiscard]] const geo::CameraIntrinsics& intrinsics() const { return intrinsics_; }
  [[nodiscard]] const std::vector<FramePose>& trajectory() const { return trajectory_; }
  [[nodiscard]] const StreamFrameResult& last() const { return result_; }
  /// The map -> field fit in use (metric), or the newest attempt.
  [[nodiscard]] const FieldFit& reported() const { return in_use_.metric ? in_use_ : attempt_; }
  std::int64_t frames_ = 0, tracked_frames_ = 0, lost_frames_ = 0, relocalisations_ = 0, metric_frames_ = 0;
  std::int64_t gyro_frames_ = 0, gyro_distrusted_frames_ = 0, gyro_unchecked_frames_ = 0;

 private:
  struct RecentPose {
    std::int64_t capture_us = 0;
    int map_id = -1;
    geo::Pose3d T_map_camera;
  };

  // Keeps this frame's map pose for pairing, pairs the shared robot pose with the frame it was made from, and
  // refits. A new map (map_id changed) starts with no pairs and no fit: its frame and scale are new. A fit that
  // fails the rules does not replace the one in use (the map's frame did not change); a better one does.
  void updateField(std::int64_t capture_us) {
    if (!field_.enabled) return;
    if (result_.map_id != field_map_id_) {
      field_map_id_ = result_.map_id;
      field_.fitter.clear();
      in_use_ = FieldFit{};
      attempt_ = FieldFit{};
    }
    if (result_.pose_valid) {
      recent_[recent_next_] = RecentPose{capture_us, result_.map_id, result_.T_world_camera};
      recent_next_ = (recent_next_ + 1) % recent_.size();
    }
    if (!robot_.has_pose || (have_paired_ && robot_.pose_capture_us == last_paired_us_)) return;
    const RecentPose* match = nullptr;
    std::int64_t best_dt = field_.pair_max_dt_us + 1;
    for (const RecentPose& p : recent_) {
      const std::int64_t dt = p.capture_us > robot_.pose_capture_us ? p.capture_us - robot_.pose_capture_us
                                                                    : robot_.pose_capture_us - p.capture_us;
      if (p.map_id == result_.map_id && dt < best_dt) {
        best_dt = dt;
        match = &p;
      }
    }
    if (match == nullptr) return;
    have_paired_ = true;
    last_paired_us_ = robot_.pose_capture_us;
    field_.fitter.add(match->T_map_camera, robot_.T_field_robot * field_.T_robot_camera);
    attempt_ = field_.fitter.fit();
    if (attempt_.metric) in_use_ = attempt_;
  }

  StreamMapper mapper_;
  geo::CameraIntrinsics intrinsics_;
  std::vector<std::uint8_t> gray_;
  std::vector<FramePose> trajectory_;
  StreamFrameResult result_;
  FieldSetup field_;
  GyroSetup gyro_;
  RobotInputs robot_;
  std::array<RecentPose, 16> recent_{};  // this camera's newest map poses by capture time (a shared pose lags a frame)
  std::size_t recent_next_ = 0;
  int field_map_id_ = -1;
  bool have_paired_ = false;
  std::int64_t last_paired_us_ = 0;
  FieldFit in_use_, attempt_;
};

}  // namespace

Expected<std::unique_ptr<FramePipeline>> makeSfmPipeline(const PipelineSetup& setup) {
  StreamCapacity cap;
  StreamOptions options;
  geo::CameraIntrinsics k = setup.intrinsics;
  cap.width_px = k.width_px;
  cap.height_px = k.height_px;
  double hfov_deg = 0;
  int record_frames = 0;
  FieldFitOptions fit_options;
  bool field_fit = true;
  std::int64_t pair_max_dt_us = 2000;
  double arena_budget_mb = 0;
  bool pools_given = false;
  GyroSetup gyro;
  double gyro_max_age_ms = 100, gyro_max_rate_deg_s = 1000;
  for (const auto& [raw_key, value] : setup.options) {
    const std::string key = raw_key.rfind("sfm.", 0) == 0 ? raw_key.substr(4) : raw_key;
    const std::map<std::string, int*> ints = {{"max_keyframes", &cap.max_keyframes},
                                              {"max_landmarks", &cap.max_landmarks},
                                              {"max_features", &cap.max_features},
                                              {"window_keyframes", &cap.window_keyframes},
                                              {"max_fixed_keyframes", &cap.max_fixed_keyframes},
                                              {"pyramid_levels", &cap.pyramid_levels},
                                              {"grid_cols", &options.corners.grid_cols},
                                              {"grid_rows", &options.corners.grid_rows},
                                              {"max_keyframe_interval", &options.max_keyframe_interval},
                                              {"record_frames", &record_frames},
                                              {"relocalise_frames", &options.relocalise_frames},
                                              {"gyro_retrust_checks", &options.prior_retrust_checks}};
    const std::map<std::string, double*> doubles = {{"field_min_inlier_fraction", &fit_options.min_inlier_fraction},
                                                    {"field_inlier_m", &fit_options.inlier_m},
                                                    {"field_inlier_deg", &fit_options.inlier_deg},
                                                    {"field_max_residual_m", &fit_options.max_residual_m},
                                                    {"field_max_residual_deg", &fit_options.max_residual_deg},
                                                    {"field_min_spread_m", &fit_options.min_spread_m},
                                                    {"field_max_scale_error", &fit_options.max_scale_error},
                                                    {"gyro_check_deg", &options.prior_check_deg},
                                                    {"gyro_check_fraction", &options.prior_check_fraction},
                                                    {"gyro_retrust_min_turn_deg", &options.prior_retrust_min_turn_deg}};
    if (auto it = ints.find(key); it != ints.end()) {
      if (!parseOptionNumber(value, *it->second)) return badOptionValue("sfm", key, value, "an integer");
      pools_given = pools_given || key == "max_keyframes" || key == "max_landmarks";
    } else if (key == "arena_budget_mb") {
      if (!parseOptionNumber(value, arena_budget_mb) || !(arena_budget_mb > 0) || arena_budget_mb > 1e6) {
        return badOptionValue("sfm", key, value, "megabytes > 0");
      }
    } else if (key == "field_pairs" || key == "field_min_inliers") {
      if (!parseOptionNumber(value, key == "field_pairs" ? fit_options.max_pairs : fit_options.min_inliers)) {
        return badOptionValue("sfm", key, value, "an integer");
      }
    } else if (key == "field_pair_max_dt_us") {
      if (!parseOptionNumber(value, pair_max_dt_us) || pair_max_dt_us < 0) return badOptionValue("sfm", key, value, "microseconds >= 0");
    } else if (key == "field_fit") {
      if (!parseOptionBool(value, field_fit)) return badOptionValue("sfm", key, value, "true or false");
    } else if (auto d = doubles.find(key); d != doubles.end()) {
      if (!parseOptionNumber(value, *d->second) || *d->second < 0) return badOptionValue("sfm", key, value, "a number >= 0");
    } else if (key == "keyframe_fraction") {
      if (!parseOptionNumber(value, options.keyframe_fraction) || options.keyframe_fraction <= 0 ||
          options.keyframe_fraction > 1) {
        return badOptionValue("sfm", key, value, "a number in (0, 1]");
      }
    } else if (key == "klt_min_eigen") {
      double e = 0;
      if (!parseOptionNumber(value, e) || !(e > 0) || e > 1) return badOptionValue("sfm", key, value, "a number in (0, 1]");
      options.klt.min_eigen = static_cast<float>(e);
    } else if (key == "klt_fb_px") {
      double px = 0;
      if (!parseOptionNumber(value, px) || px < 0 || px > 100) return badOptionValue("sfm", key, value, "pixels in [0, 100] (0: off)");
      options.klt_fb_px = static_cast<float>(px);
    } else if (key == "initialise_while_lost") {
      if (!parseOptionBool(value, options.initialise_while_lost)) return badOptionValue("sfm", key, value, "true or false");
    } else if (key == "klt_skip_flat_coarse") {
      if (!parseOptionBool(value, options.klt.skip_flat_coarse_levels)) return badOptionValue("sfm", key, value, "true or false");
    } else if (key == "gyro") {
      if (!parseOptionBool(value, gyro.enabled)) return badOptionValue("sfm", key, value, "true or false");
    } else if (key == "gyro_max_age_ms") {
      if (!parseOptionNumber(value, gyro_max_age_ms) || gyro_max_age_ms < 0 || gyro_max_age_ms > 10'000)
        return badOptionValue("sfm", key, value, "milliseconds in [0, 10000]");
    } else if (key == "gyro_max_rate_deg_s") {
      if (!parseOptionNumber(value, gyro_max_rate_deg_s) || !(gyro_max_rate_deg_s > 0) || gyro_max_rate_deg_s > 1e5)
        return badOptionValue("sfm", key, value, "degrees per second in (0, 100000]");
    } else if (key == "hfov_deg") {
      if (!parseOptionNumber(value, hfov_deg) || hfov_deg <= 1 || hfov_deg >= 179) return badOptionValue("sfm", key, value, "degrees in (1, 179)");
    } else {
      return std::unexpected(makeError(Errc::kInvalidConfig, "unknown sfm option (see docs/SFM.md)", "sfm.%s",
                                       key.c_str()));
    }
  }
  if (options.corners.grid_cols < 1 || options.corners.grid_rows < 1 || options.corners.grid_cols > 256 ||
      options.corners.grid_rows > 256) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "sfm grid out of range", "%dx%d cells",
                                     options.corners.grid_cols, options.corners.grid_rows));
  }
  if (options.relocalise_frames < 0 || options.relocalise_frames > 100'000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "sfm.relocalise_frames out of range (0: no relocalisation)",
                                     "%d", options.relocalise_frames));
  }
  if (options.prior_retrust_checks < 0 || options.prior_retrust_checks > 100'000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "sfm gyro option out of range (0-100000)",
                                     "sfm.gyro_retrust_checks=%d", options.prior_retrust_checks));
  }
  gyro.turns = sfm::stream::GyroTurns(static_cast<std::int64_t>(std::llround(gyro_max_age_ms * 1e3)),
                                      gyro_max_rate_deg_s * geo::kRadPerDeg);
  if (record_frames < 0 || record_frames > 10'000'000) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "sfm.record_frames out of range", "%d", record_frames));
  }
  if (!(k.fx > 0)) {
    if (hfov_deg <= 0) {
      return fail(Errc::kInvalidConfig,
                  "the sfm pipeline needs intrinsics: give --calibration, a camera.json with intrinsics, or "
                  "--set sfm.hfov_deg=<horizontal field of view>");
    }
    k = geo::intrinsicsFromHfov(k.width_px, k.height_px, hfov_deg * std::numbers::pi / 180.0);
  }
  if (arena_budget_mb > 0) {
    // The board gives this camera's map a memory budget: the keyframe and landmark pools are the largest that fit.
    if (pools_given) {
      return fail(Errc::kInvalidConfig,
                  "sfm.arena_budget_mb sizes max_keyframes and max_landmarks itself: give the budget or the pool "
                  "sizes, not both");
    }
    auto sized = sfm::stream::capacityForArenaBudget(cap, static_cast<std::size_t>(arena_budget_mb * 1024 * 1024), options);
    if (!sized) return std::unexpected(sized.error());
    cap = *sized;
  }
  auto mapper = StreamMapper::create(cap, k, options);
  if (!mapper) return std::unexpected(mapper.error());
  auto fitter = FieldFitter::create(fit_options);
  if (!fitter) return std::unexpected(fitter.error());
  FieldSetup field{field_fit, std::move(*fitter), setup.T_robot_camera, pair_max_dt_us};
  std::fprintf(stderr,
               "fovea sfm: arena %zu bytes (%d keyframes, %d landmarks, %d features per frame, %d observations, "
               "local BA window %d + %d fixed, %dx%d, %d pyramid levels)\n",
               mapper->arenaBytes(), cap.max_keyframes, cap.max_landmarks, cap.max_features,
               cap.max_keyframes * cap.max_features, cap.window_keyframes, cap.max_fixed_keyframes, cap.width_px,
               cap.height_px, cap.pyramid_levels);
  return std::unique_ptr<FramePipeline>(
      std::make_unique<SfmPipeline>(std::move(*mapper), k, record_frames, std::move(field), gyro));
}

Status writeSfmOutputs(const FramePipeline& pipeline, const std::filesystem::path& dir,
                       const std::function<std::string(std::int64_t)>& image_name) {
  const auto* sfm = dynamic_cast<const SfmPipeline*>(&pipeline);
  if (sfm == nullptr) return fail(Errc::kInvalidArgument, "not an sfm pipeline");
  const StreamMapper& m = sfm->mapper();
  if (m.keyframeCount() == 0) {
    return fail(Errc::kDegenerate, "the sfm pipeline never initialised a map (too little parallax or texture?)");
  }
  const geo::CameraIntrinsics& k = sfm->intrinsics();
  // In the field frame when the fit in use is metric (camera poses and points through the same similarity).
  const FieldFit& fit = sfm->reported();
  auto toOut = [&](const geo::Pose3d& T_map_camera) { return fit.metric ? fit.apply(T_map_camera) : T_map_camera; };
  hal::SfmModel model;
  hal::SfmCamera camera;
  camera.width_px = k.width_px;
  camera.height_px = k.height_px;
  camera.params = {k.fx, k.fy, k.cx, k.cy};
  model.cameras.push_back(camera);
  const sfm::Pinhole<double> K{k.fx, k.fy, k.cx, k.cy};
  std::map<int, std::size_t> point_of_landmark;
  std::vector<double> error_sum;
  m.forEachLandmark([&](int index, const Eigen::Vector3d& p, std::uint8_t gray) {
    hal::SfmPoint point;
    point.id = model.points.size() + 1;
    point.p_world = fit.metric ? fit.map_to_field * p : p;
    point.rgb = {gray, gray, gray};
    point_of_landmark[index] = model.points.size();
    model.points.push_back(point);
  });
  error_sum.assign(model.points.size(), 0.0);
  m.forEachKeyframe([&](const sfm::stream::StreamKeyframeView& kf, int i) {
    hal::SfmImage image;
    image.id = static_cast<std::uint32_t>(model.images.size() + 1);
    image.name = image_name(kf.frame_index);
    image.T_camera_world = toOut(kf.T_camera_world.inverse()).inverse();
    m.forEachObservation(i, [&](int landmark, const Eigen::Vector2d& px) {
      const auto it = point_of_landmark.find(landmark);
      if (it == point_of_landmark.end()) return;
      hal::SfmPoint& point = model.points[it->second];
      point.track.push_back({image.id, static_cast<std::uint32_t>(image.points2d_px.size())});
      bool valid = false;
      const Eigen::Vector2d r =
          sfm::reprojectionResidual<double>(K, image.T_camera_world, point.p_world, px, nullptr, nullptr, &valid);
      error_sum[it->second] += valid ? r.norm() : 0.0;
      image.points2d_px.push_back(px);
      image.point3d_ids.push_back(static_cast<std::int64_t>(point.id));
    });
    model.images.push_back(std::move(image));
  });
  // Points no keyframe observes any more (all their observations dropped as outliers) are left out.
  std::vector<hal::SfmPoint> kept;
  std::map<std::uint64_t, std::uint64_t> new_id;
  for (std::size_t i = 0; i < model.points.size(); ++i) {
    hal::SfmPoint& p = model.points[i];
    if (p.track.empty()) continue;
    p.error_px = error_sum[i] / static_cast<double>(p.track.size());
    new_id[p.id] = kept.size() + 1;
    p.id = kept.size() + 1;
    kept.push_back(std::move(p));
  }
  model.points = std::move(kept);
  for (auto& image : model.images) {
    for (auto& id : image.point3d_ids) id = static_cast<std::int64_t>(new_id[static_cast<std::uint64_t>(id)]);
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  FOVEA_TRY(hal::writeColmapText(model, dir));
  FOVEA_TRY(hal::writePly(dir / "points.ply", model));
  std::vector<hal::TumPose> poses;
  const int map_id = sfm->last().map_id;
  for (const auto& f : sfm->trajectory()) {
    if (f.map_id == map_id) poses.push_back({static_cast<double>(f.position), toOut(f.T_world_camera)});
  }
  FOVEA_TRY(hal::writeTum(dir / "trajectory.tum", poses));
  return {};
}

std::string sfmSummary(const FramePipeline& pipeline) {
  const auto* sfm = dynamic_cast<const SfmPipeline*>(&pipeline);
  if (sfm == nullptr) return "not an sfm pipeline";
  std::array<char, 512> text{};
  const int n = std::snprintf(
      text.data(), text.size(),
      "%lld frames, %lld with a pose, %lld lost, %lld relocalised, %d map reset(s), gyro prior on %lld frames "
      "(not on %lld distrusted, %lld unchecked); final map: %d keyframes, %d landmarks ",
      static_cast<long long>(sfm->frames_), static_cast<long long>(sfm->tracked_frames_),
      static_cast<long long>(sfm->lost_frames_), static_cast<long long>(sfm->relocalisations_), sfm->last().map_id,
      static_cast<long long>(sfm->gyro_frames_), static_cast<long long>(sfm->gyro_distrusted_frames_),
      static_cast<long long>(sfm->gyro_unchecked_frames_), sfm->mapper().keyframeCount(),
      sfm->mapper().landmarkCount());
  const FieldFit& f = sfm->reported();
  const auto rest = static_cast<std::size_t>(std::max(0, n));
  if (f.metric) {
    std::snprintf(text.data() + rest, text.size() - rest,
                  "(scale metric, field frame: %lld frames with a field pose; fit over %d tag pose pairs, %d inliers, "
                  "residual %.3f m / %.2f deg, spread %.2f m, %.4g m per map unit +- %.1f %%)",
                  static_cast<long long>(sfm->metric_frames_), f.pairs, f.inliers, f.residual_m, f.residual_deg,
                  f.spread_m, f.map_to_field.scale, 100 * f.scale_error);
  } else {
    std::snprintf(text.data() + rest, text.size() - rest,
                  "(scale arbitrary: %d tag pose pairs, %d inliers, residual %.3f m, spread %.2f m)", f.pairs,
                  f.inliers, f.residual_m, f.spread_m);
  }
  return text.data();
}

}  // namespace fovea::fw
