// The "tags" FramePipeline: gray (or BGR/YUYV converted once into a preallocated buffer) frames in, detections,
// per-tag poses, the field pose and aiming out; options from --set tags.<key>=<value>.
#include "pipelines/tag_pipeline.hpp"

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <opencv2/imgproc.hpp>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"
#include "pipelines/nt4_transform.hpp"
#include "pipelines/pipeline_options.hpp"

namespace fovea::fw {
namespace {

/// Largest frame the conversion buffer holds when the camera has no calibration to give its size.
constexpr int kMaxUncalibratedWidth = 1920;
constexpr int kMaxUncalibratedHeight = 1200;

// The flat, trivially copyable copy of one frame's result (snapshot()): a header, then `capacity` detection
// records, then one aim record per configured target. The logger thread turns it into the same JSON
// resultJson() writes (resultJson() itself goes through it), so the two cannot drift apart.
struct SnapPose {
  double t[3];
  double q[4];  // w, x, y, z (w >= 0, as Pose3::quaternionWxyz)
};

SnapPose snapPose(const geo::Pose3d& T) {
  const auto q = T.quaternionWxyz();
  return {{T.t.x(), T.t.y(), T.t.z()}, {q[0], q[1], q[2], q[3]}};
}

nlohmann::json poseJson(const SnapPose& p) {
  return {{"t", {p.t[0], p.t[1], p.t[2]}}, {"q", {p.q[0], p.q[1], p.q[2], p.q[3]}}};
}

struct SnapDetection {
  std::int32_t id;
  std::int32_t hamming;
  float decision_margin;
  bool has_pose;   // an observation with a valid IPPE pose exists for this detection
  bool in_layout;
  bool used;
  double corners_px[4][2];
  SnapPose T_camera_tag;
  SnapPose T_camera_tag_alt;
  double ambiguity;
  double reprojection_px[2];
};

/// How a frame was searched (ROI mode, docs/TAGS.md); "search" in the result's counts.
enum class Search : std::uint8_t { kFull, kRegions, kNone };

constexpr const char* searchName(Search s) {
  switch (s) {
    case Search::kFull: return "full";
    case Search::kRegions: return "regions";
    case Search::kNone: return "none";
  }
  return "full";
}

/// Why a frame was searched as it was ("search_reason" in the result's counts): what to tune when full scans
/// eat the CPU (docs/TAGS.md).
enum class SearchReason : std::uint8_t {
  kRoiOff,           ///< full: ROI mode off, no calibration or no layout
  kPeriodic,         ///< full: roi_full_every came round
  kNoPose,           ///< full: no fresh pose of this camera's, and no fresh shared pose ruling every tag out
  kSharedPose,       ///< regions: only another camera's pose, and it puts tags in view
  kSharedPoseMissed, ///< full: such regions found no tag in the last two frames (then idle as with no pose)
  kTooManyRegions,   ///< full: more predicted regions than roi_max_regions
  kFewerTags,        ///< full after regions: a tag of the last frame still in view by its velocity was not found
  kOwnPose,          ///< regions: predicted from this camera's own recent pose (and where tags were last frame)
  kSeenTags,         ///< regions: no fresh pose of ours, but tags were seen last frame: searched where they were
  kNoTagInView,      ///< none: a fresh pose (own or shared) puts no tag in view
  kIdle,             ///< none: no (useful) pose, the last two full scans found nothing (roi_idle_every)
};

constexpr const char* searchReasonName(SearchReason r) {
  switch (r) {
    case SearchReason::kRoiOff: return "roi-off";
    case SearchReason::kPeriodic: return "periodic";
    case SearchReason::kNoPose: return "no-pose";
    case SearchReason::kSharedPose: return "shared-pose";
    case SearchReason::kSharedPoseMissed: return "shared-pose-missed";
    case SearchReason::kTooManyRegions: return "too-many-regions";
    case SearchReason::kFewerTags: return "fewer-tags";
    case SearchReason::kOwnPose: return "own-pose";
    case SearchReason::kSeenTags: return "seen-tags";
    case SearchReason::kNoTagInView: return "no-tag-in-view";
    case SearchReason::kIdle: return "idle";
  }
  return "roi-off";
}

struct SnapHeader {
  std::int32_t detection_count;
  std::int32_t aim_count;
  std::int32_t regions;  // ROI mode: regions searched (0: a full scan)
  Search search;
  SearchReason search_reason;
  tags::DetectionCounts counts;
  bool field_valid;
  bool field_has_alternative;
  tags::PoseChoice field_choice;
  bool field_gyro_rejected;
  std::int32_t field_tags_used;
  std::int32_t field_tags_dropped;
  SnapPose T_field_camera;
  SnapPose T_field_robot;
  SnapPose T_field_robot_alt;
  double robot_2d[3];  // x, y, yaw
  double rms_px;
  double std_devs[6];  // x, y, z, roll, pitch, yaw
  double field_ambiguity;
};

static_assert(std::is_trivially_copyable_v<SnapHeader> && std::is_trivially_copyable_v<SnapDetection> &&
              std::is_trivially_copyable_v<tags::AimSolution>);
static_assert(alignof(SnapHeader) <= alignof(std::max_align_t) && sizeof(SnapHeader) % alignof(SnapDetection) == 0 &&
              sizeof(SnapDetection) % alignof(tags::AimSolution) == 0);

class TagPipeline final : public FramePipeline {
 public:
  TagPipeline(const PipelineSetup& setup, TagPipelineConfig config, tags::TagDetector detector)
      : camera_name_(setup.camera_name),
        intrinsics_(setup.intrinsics),
        T_robot_camera_(setup.T_robot_camera),
        layout_(setup.layout),
        calibrated_(setup.intrinsics.fx > 0 && setup.intrinsics.width_px > 0),
        config_(std::move(config)),
        detector_(std::move(detector)),
        detections_(static_cast<std::size_t>(config_.detector.capacity)),
        observations_(static_cast<std::size_t>(config_.detector.capacity)),
        solver_(config_.detector.capacity, 1),
        regions_(static_cast<std::size_t>(config_.roi.max_regions)),
        seen_(static_cast<std::size_t>(config_.detector.capacity)),
        seen_before_(static_cast<std::size_t>(config_.detector.capacity)),
        aims_(config_.aim_targets.size()) {
    const int w = calibrated_ ? intrinsics_.width_px : kMaxUncalibratedWidth;
    const int h = calibrated_ ? intrinsics_.height_px : kMaxUncalibratedHeight;
    gray_.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), 0);
    gray_capacity_px_ = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  }

  [[nodiscard]] std::string_view name() const override { return "tags"; }

  [[nodiscard]] Status process(const hal::Frame& frame) override {
    detections_.clear();
    observations_.clear();
    view_ = {};
    field_ = {};
    aims_.clear();
    counts_ = {};
    auto gray = grayOf(frame.planes);
    if (!gray) return std::unexpected(gray.error());
    frame_width_px_ = gray->width();
    frame_height_px_ = gray->height();
    if (calibrated_ && (gray->width() != intrinsics_.width_px || gray->height() != intrinsics_.height_px)) {
      return std::unexpected(makeError(Errc::kBadInput,
                                       "frame size differs from the camera calibration's resolution (recalibrate "
                                       "or use a calibration made at this size)",
                                       "camera '%s': frame %dx%d, calibration %dx%d", camera_name_.c_str(),
                                       gray->width(), gray->height(), intrinsics_.width_px, intrinsics_.height_px));
    }
    const geo::FieldLayout* filter = config_.filter_by_layout ? layout_ : nullptr;
    search_ = planSearch(frame.info.capture_us, gray->width(), gray->height());
    if (search_ == Search::kRegions) {
      // Only where the pose says tags are, at the ROI decimation; the same filters, frame coordinates.
      for (const PixelRect& r : regions_) {
        zarray_t* raw = detector_.detectRaw(gray->sub(r), config_.roi.decimate);
        detector_.collectRegion(raw, r, gray->width(), gray->height(), filter, detections_, counts_);
        tags::TagDetector::release(raw);
      }
      // A tag of the last frame that its velocity keeps in view is missing (it left its region, or the
      // prediction is off): scan the whole frame now rather than wait for the next full scan.
      if (lostTagInView(frame.info.capture_us, gray->width(), gray->height())) {
        search_ = Search::kFull;
        search_reason_ = SearchReason::kFewerTags;
      }
      // Regions from another camera's pose that find nothing: after two such frames, full scans until this
      // camera sees a tag (that pose, or this camera's T_robot_camera, may be off).
      if (search_reason_ == SearchReason::kSharedPose && detections_.empty()) ++shared_misses_;
    }
    if (search_ == Search::kFull) {
      zarray_t* raw = detector_.detectRaw(*gray);
      detector_.collect(raw, gray->width(), gray->height(), filter, detections_, counts_);
      tags::TagDetector::release(raw);
      frames_since_full_ = 0;
      empty_full_scans_ = detections_.empty() ? empty_full_scans_ + 1 : 0;
    } else {
      ++frames_since_full_;
    }
    if (!detections_.empty()) shared_misses_ = 0;  // this camera sees tags: its own regions from here
    rememberSeenTags(frame.info.capture_us);
    if (!calibrated_) return {};
    tags::solveTagPoses(intrinsics_, detections_.span(), layout_, config_.estimator.tag_size_m, observations_);
    if (layout_ != nullptr) {
      tags::PosePrior prior;
      if (last_valid_ && frame.info.capture_us - last_capture_us_ <= static_cast<std::int64_t>(config_.prior_max_age_s * 1e6)) {
        prior.has_last = true;
        prior.last_T_field_robot = last_T_field_robot_;
      }
      // The robot's gyro heading (robot_orientation_set over NT4) picks between a lone tag's two solutions.
      if (robot_.has_yaw && robot_.age_us <= static_cast<std::int64_t>(config_.prior_max_age_s * 1e6)) {
        prior.has_gyro_yaw = true;
        prior.gyro_yaw_rad = robot_.yaw_rad;
      }
      view_ = tags::CameraTags{&intrinsics_, T_robot_camera_, frame.info.capture_us, observations_.span()};
      field_ = solver_.solve(std::span<const tags::CameraTags>(&view_, 1), config_.estimator, prior);
      if (field_.valid) {
        last_valid_ = true;
        last_T_field_robot_ = field_.T_field_robot;
        last_capture_us_ = frame.info.capture_us;
      }
    }
    for (const tags::AimTarget& target : config_.aim_targets) {
      tags::AimSolution a;
      if (field_.valid) {
        a = tags::aimFromFieldPose(field_.T_field_robot, target);
      } else {
        // A target's own tag, the least ambiguous one seen.
        const tags::TagObservation* best = nullptr;
        for (const auto& o : observations_) {
          if (o.pose_valid && o.field_tag != nullptr && tags::targetHasTag(target, o.det.id) &&
              (best == nullptr || o.ambiguity < best->ambiguity)) {
            best = &o;
          }
        }
        if (best != nullptr) a = tags::aimFromTag(T_robot_camera_, best->T_camera_tag, *best->field_tag, target);
      }
      aims_.push_back(a);
    }
    return {};
  }

  void resultJson(nlohmann::json& out) const override {
    // Through the snapshot, so the logger's JSON (snapshotJson) and this one are the same code.
    std::vector<std::max_align_t> buffer((snapshotBytes() + sizeof(std::max_align_t) - 1) / sizeof(std::max_align_t));
    snapshot(buffer.data());
    snapshotJson(buffer.data(), out);
  }

  [[nodiscard]] std::size_t snapshotBytes() const override {
    return sizeof(SnapHeader) + detections_.capacity() * sizeof(SnapDetection) +
           config_.aim_targets.size() * sizeof(tags::AimSolution);
  }

  void snapshot(void* dst) const override {
    auto* bytes = static_cast<std::byte*>(dst);
    SnapHeader h{};
    h.detection_count = static_cast<std::int32_t>(detections_.size());
    h.aim_count = static_cast<std::int32_t>(aims_.size());
    h.counts = counts_;
    h.regions = search_ == Search::kRegions ? static_cast<std::int32_t>(regions_.size()) : 0;
    h.search = search_;
    h.search_reason = search_reason_;
    h.field_valid = field_.valid;
    if (field_.valid) {
      h.field_has_alternative = field_.has_alternative;
      h.field_choice = field_.choice;
      h.field_gyro_rejected = field_.gyro_rejected;
      h.field_tags_used = field_.tags_used;
      h.field_tags_dropped = field_.tags_dropped;
      h.T_field_camera = snapPose(field_.T_field_camera);
      h.T_field_robot = snapPose(field_.T_field_robot);
      h.T_field_robot_alt = snapPose(field_.T_field_robot_alt);
      h.robot_2d[0] = field_.robot_2d.x_m;
      h.robot_2d[1] = field_.robot_2d.y_m;
      h.robot_2d[2] = field_.robot_2d.theta_rad;
      h.rms_px = field_.rms_px;
      const auto& sd = field_.std_devs;
      const double std_devs[6] = {sd.x_m, sd.y_m, sd.z_m, sd.roll_rad, sd.pitch_rad, sd.yaw_rad};
      std::memcpy(h.std_devs, std_devs, sizeof std_devs);
      h.field_ambiguity = field_.ambiguity;
    }
    std::memcpy(bytes, &h, sizeof h);
    std::byte* det_bytes = bytes + sizeof(SnapHeader);
    for (std::size_t i = 0; i < detections_.size(); ++i) {
      const tags::TagDetection& d = detections_[i];
      SnapDetection s{};
      s.id = d.id;
      s.hamming = d.hamming;
      s.decision_margin = d.decision_margin;
      for (std::size_t c = 0; c < 4; ++c) {
        s.corners_px[c][0] = d.corners_px[c].x();
        s.corners_px[c][1] = d.corners_px[c].y();
      }
      const tags::TagObservation* o = i < observations_.size() ? &observations_[i] : nullptr;
      if (o != nullptr && o->pose_valid) {
        s.has_pose = true;
        s.T_camera_tag = snapPose(o->T_camera_tag);
        s.T_camera_tag_alt = snapPose(o->T_camera_tag_alt);
        s.ambiguity = o->ambiguity;
        s.reprojection_px[0] = o->ippe.error_px[0];
        s.reprojection_px[1] = o->ippe.error_px[1];
        s.in_layout = o->field_tag != nullptr;
        s.used = o->used;
      }
      std::memcpy(det_bytes + i * sizeof(SnapDetection), &s, sizeof s);
    }
    std::byte* aim_bytes = det_bytes + detections_.capacity() * sizeof(SnapDetection);
    for (std::size_t i = 0; i < aims_.size(); ++i) {
      std::memcpy(aim_bytes + i * sizeof(tags::AimSolution), &aims_[i], sizeof(tags::AimSolution));
    }
  }

  void snapshotJson(const void* src, nlohmann::json& out) const override {
    const auto* bytes = static_cast<const std::byte*>(src);
    SnapHeader h;
    std::memcpy(&h, bytes, sizeof h);
    const std::byte* det_bytes = bytes + sizeof(SnapHeader);
    const std::byte* aim_bytes = det_bytes + detections_.capacity() * sizeof(SnapDetection);
    out = nlohmann::json::object();
    nlohmann::json dets = nlohmann::json::array();
    nlohmann::json used = nlohmann::json::array();
    for (std::int32_t i = 0; i < h.detection_count; ++i) {
      SnapDetection d;
      std::memcpy(&d, det_bytes + static_cast<std::size_t>(i) * sizeof(SnapDetection), sizeof d);
      nlohmann::json j = {{"id", d.id}, {"hamming", d.hamming}, {"decision_margin", d.decision_margin}};
      nlohmann::json corners = nlohmann::json::array();
      for (const auto& c : d.corners_px) corners.push_back({c[0], c[1]});
      j["corners_px"] = corners;
      if (d.has_pose) {
        j["T_camera_tag"] = poseJson(d.T_camera_tag);
        j["T_camera_tag_alt"] = poseJson(d.T_camera_tag_alt);
        j["ambiguity"] = d.ambiguity;
        j["reprojection_px"] = {d.reprojection_px[0], d.reprojection_px[1]};
        j["in_layout"] = d.in_layout;
        j["used"] = d.used;
        if (d.used) used.push_back(d.id);
      } else {
        j["T_camera_tag"] = nullptr;
        j["ambiguity"] = nullptr;
      }
      dets.push_back(std::move(j));
    }
    out["detections"] = std::move(dets);
    if (h.field_valid) {
      nlohmann::json f;
      f["T_field_camera"] = poseJson(h.T_field_camera);
      f["T_field_robot"] = poseJson(h.T_field_robot);
      f["tags_used"] = std::move(used);
      f["tag_count"] = h.field_tags_used;
      f["tags_dropped"] = h.field_tags_dropped;
      f["robot_2d"] = {{"x_m", h.robot_2d[0]}, {"y_m", h.robot_2d[1]}, {"yaw_rad", h.robot_2d[2]}};
      f["rms_px"] = h.rms_px;
      f["std_devs"] = {{"x_m", h.std_devs[0]},        {"y_m", h.std_devs[1]},         {"z_m", h.std_devs[2]},
                       {"roll_rad", h.std_devs[3]}, {"pitch_rad", h.std_devs[4]}, {"yaw_rad", h.std_devs[5]}};
      f["choice"] = tags::poseChoiceName(h.field_choice);
      f["gyro_rejected"] = h.field_gyro_rejected;
      if (h.field_has_alternative) {
        f["ambiguity"] = h.field_ambiguity;
        f["T_field_robot_alt"] = poseJson(h.T_field_robot_alt);
      }
      out["field_pose"] = std::move(f);
    } else {
      out["field_pose"] = nullptr;
    }
    nlohmann::json aims = nlohmann::json::array();
    for (std::int32_t i = 0; i < h.aim_count; ++i) {
      tags::AimSolution a;
      std::memcpy(&a, aim_bytes + static_cast<std::size_t>(i) * sizeof(tags::AimSolution), sizeof a);
      const char* target = config_.aim_targets[static_cast<std::size_t>(i)].name;
      if (a.source == tags::AimSource::kNone) {
        aims.push_back({{"target", target}, {"source", nullptr}});
        continue;
      }
      nlohmann::json j = {{"target", target},
                          {"source", a.source == tags::AimSource::kFieldPose ? "field_pose" : "tag"},
                          {"yaw_error_rad", a.yaw_error_rad},
                          {"distance_m", a.distance_m},
                          {"height_m", a.height_m}};
      if (a.source == tags::AimSource::kTagRelative) j["tag_id"] = a.tag_id;
      aims.push_back(std::move(j));
    }
    out["aim"] = std::move(aims);
    const tags::DetectionCounts& c = h.counts;
    out["counts"] = {{"raw", c.raw},
                     {"kept", c.kept},
                     {"rejected_hamming", c.rejected_hamming},
                     {"rejected_margin", c.rejected_margin},
                     {"rejected_edge", c.rejected_edge},
                     {"rejected_unknown_id", c.rejected_unknown_id},
                     {"dropped_capacity", c.dropped_capacity},
                     {"regions", h.regions},
                     {"search", searchName(h.search)},
                     {"search_reason", searchReasonName(h.search_reason)}};
  }

  void setRobotInputs(const RobotInputs& inputs) override { robot_ = inputs; }
  [[nodiscard]] bool robotPose(geo::Pose3d& T_field_robot) const override {
    if (field_.valid) T_field_robot = field_.T_field_robot;
    return field_.valid;
  }
  [[nodiscard]] const tags::CameraTags* fusionTags() const override {
    return view_.intrinsics != nullptr ? &view_ : nullptr;
  }

  void fillPublished(nt4::CameraSnapshot& out) const override {
    // WPILib camera axes (X forward, Y left, Z up) from OpenCV's (x right, y down, z forward).
    const geo::Pose3d T_cameraWpi_camera(geo::R_cameraWpi_camera<double>(), geo::Vec3<double>::Zero());
    const geo::Pose3d T_camera_cameraWpi = T_cameraWpi_camera.inverse();
    const double image_area_px = static_cast<double>(frame_width_px_) * static_cast<double>(frame_height_px_);
    const bool multitag = field_.valid && field_.choice == tags::PoseChoice::kMultiTag;
    std::size_t n = 0;
    for (std::size_t i = 0; i < detections_.size() && n < nt4::CameraSnapshot::kMaxTags; ++i) {
      const tags::TagDetection& d = detections_[i];
      nt4::TagObservation& t = out.tags[n++];
      t = {};
      t.id = d.id;
      for (std::size_t c = 0; c < 4; ++c) t.corners_px[c] = {d.corners_px[c].x(), d.corners_px[c].y()};
      // Shoelace area of the quad (corners counter-clockwise in the image, so take the magnitude).
      double twice_area = 0;
      for (std::size_t c = 0; c < 4; ++c) {
        const auto& p = d.corners_px[c];
        const auto& q = d.corners_px[(c + 1) % 4];
        twice_area += p.x() * q.y() - q.x() * p.y();
      }
      t.area_percent = image_area_px > 0 ? 100.0 * 0.5 * std::abs(twice_area) / image_area_px : 0.0;
      // In-image rotation of the tag's bottom edge (corner 0 to 1), counter-clockwise positive as seen.
      const geo::Vec2<double> edge = d.corners_px[1] - d.corners_px[0];
      t.skew_deg = std::atan2(-edge.y(), edge.x()) * geo::kDegPerRad;
      if (calibrated_) {
        // Azimuth and elevation of the ray through the undistorted centre.
        if (auto xy = geo::undistortNormalized<double>(intrinsics_, d.center_px); xy) {
          t.tx_deg = std::atan(xy->x()) * geo::kDegPerRad;
          t.ty_deg = std::atan2(-xy->y(), std::hypot(1.0, xy->x())) * geo::kDegPerRad;
        }
      }
      const tags::TagObservation* o = i < observations_.size() ? &observations_[i] : nullptr;
      if (o == nullptr || !o->pose_valid) continue;
      t.ambiguity = o->ambiguity;
      t.distance_camera_m = o->T_camera_tag.t.norm();
      t.distance_robot_m = (T_robot_camera_ * o->T_camera_tag.t).norm();
      t.T_camera_tag_best = transform3(T_cameraWpi_camera * o->T_camera_tag);
      t.T_camera_tag_alt = transform3(T_cameraWpi_camera * o->T_camera_tag_alt);
      t.used_in_pose = multitag && o->used;
    }
    out.tag_count = static_cast<std::uint8_t>(n);
    out.has_pose = field_.valid;
    out.has_multitag = multitag;
    if (field_.valid) {
      out.T_field_robot = transform3(field_.T_field_robot);
      const auto& sd = field_.std_devs;
      out.std_devs = {sd.x_m, sd.y_m, sd.z_m, sd.roll_rad, sd.pitch_rad, sd.yaw_rad};
    } else {
      out.T_field_robot = {};
      out.std_devs = {};
    }
    if (out.has_multitag) {
      out.T_field_camera = transform3(field_.T_field_camera * T_camera_cameraWpi);
      out.multitag_reprojection_px = field_.rms_px;
    } else {
      out.T_field_camera = {};
      out.multitag_reprojection_px = 0;
    }
  }

  void configJson(nlohmann::json& out) const override {
    const auto& d = config_.detector;
    const auto& e = config_.estimator;
    out = {{"family", tags::familyName(d.family)},
           {"bits_corrected", d.bits_corrected},
           {"decode_table_mib",
            static_cast<double>(tags::quickDecodeTableBytes(d.family, d.bits_corrected)) / (1024.0 * 1024.0)},
           {"threads", d.threads},
           {"decimate", d.decimate},
           {"sigma", d.sigma},
           {"refine_edges", d.refine_edges},
           {"sharpening", d.sharpening},
           {"max_hamming", d.max_hamming},
           {"min_decision_margin", d.min_decision_margin},
           {"edge_margin_px", d.edge_margin_px},
           {"capacity", d.capacity},
           {"tag_size_m", e.tag_size_m},
           {"ambiguity_threshold", e.ambiguity_threshold},
           {"gyro_max_disagreement_deg", e.gyro_max_disagreement_rad * geo::kDegPerRad},
           {"gyro_constrained", e.gyro_constrained},
           {"gyro_constrained_max_rms_px", e.gyro_constrained_max_rms_px},
           {"huber_px", e.solver.huber_px},
           {"corner_sigma_px", e.solver.corner_sigma_px},
           {"outlier_tag_px", e.solver.outlier_tag_px},
           {"filter_by_layout", config_.filter_by_layout},
           {"prior_max_age_s", config_.prior_max_age_s},
           {"roi", config_.roi.enabled},
           {"roi_full_every", config_.roi.full_every},
           {"roi_margin", config_.roi.margin},
           {"roi_min_margin_px", config_.roi.min_margin_px},
           {"roi_decimate", config_.roi.decimate},
           {"roi_max_regions", config_.roi.max_regions},
           {"roi_skip_max_age_s", config_.roi.skip_max_age_s},
           {"roi_shared_pose", config_.roi.shared_pose},
           {"roi_min_tag_px", config_.roi.min_tag_px},
           {"roi_idle_every", config_.roi.idle_every},
           {"calibrated", calibrated_},
           {"layout", layout_ != nullptr ? nlohmann::json(layout_->name) : nlohmann::json(nullptr)}};
    nlohmann::json targets = nlohmann::json::array();
    for (const auto& t : config_.aim_targets) targets.push_back(t.name);
    out["aim_targets"] = std::move(targets);
  }

 private:
  /// How this frame is searched in ROI mode (docs/TAGS.md). Regions come from this camera's own recent field
  /// pose (its tags, its flips) and the last frame's detections; with neither, from the newest pose of any
  /// camera (RobotInputs, shared by the daemon; roi_shared_pose) while those regions keep finding tags. A
  /// frame is not searched at all when a fresh pose (roi_skip_max_age_s) puts no tag in view, which spares a
  /// camera facing no tag its full scans. A full scan otherwise: mode off, no such pose, a full scan due, or
  /// more regions than allowed.
  Search planSearch(std::int64_t capture_us, int width, int height) {
    const auto result = [this](Search s, SearchReason why) {
      search_reason_ = why;
      return s;
    };
    const tags::RoiConfig& c = config_.roi;
    if (!c.enabled || !calibrated_ || layout_ == nullptr) return result(Search::kFull, SearchReason::kRoiOff);
    if (frames_since_full_ + 1 >= c.full_every) return result(Search::kFull, SearchReason::kPeriodic);
    const auto skip_age_us = static_cast<std::int64_t>(c.skip_max_age_s * 1e6);
    const std::span<const tags::SeenTag> seen(seen_.data(), seen_.size());
    const double seen_dt_s = 1e-6 * static_cast<double>(capture_us - seen_capture_us_);
    if (last_valid_ && capture_us - last_capture_us_ <= static_cast<std::int64_t>(config_.prior_max_age_s * 1e6)) {
      // Where the pose says the tags are, and where tags were last frame (a pose can be off or going stale).
      if (!predictRegions(last_T_field_robot_, width, height) ||
          !tags::addSeenTagRegions(seen, seen_dt_s, width, height, c, regions_)) {
        return result(Search::kFull, SearchReason::kTooManyRegions);
      }
      if (!regions_.empty()) return result(Search::kRegions, SearchReason::kOwnPose);
      if (capture_us - last_capture_us_ <= skip_age_us) return result(Search::kNone, SearchReason::kNoTagInView);
    }
    if (!seen.empty()) {
      regions_.clear();
      if (!tags::addSeenTagRegions(seen, seen_dt_s, width, height, c, regions_)) {
        return result(Search::kFull, SearchReason::kTooManyRegions);
      }
      return result(Search::kRegions, SearchReason::kSeenTags);
    }
    SearchReason full_reason = SearchReason::kNoPose;
    if (c.shared_pose && robot_.has_pose && capture_us - robot_.pose_capture_us <= skip_age_us &&
        predictRegions(robot_.T_field_robot, width, height, kSharedPoseMarginScale)) {
      if (regions_.empty()) return result(Search::kNone, SearchReason::kNoTagInView);
      if (shared_misses_ < 2) return result(Search::kRegions, SearchReason::kSharedPose);
      // The tags it predicts were not found in their regions: what is left is as if there were no pose.
      full_reason = SearchReason::kSharedPoseMissed;
    }
    if (empty_full_scans_ >= 2 && frames_since_full_ + 1 < c.idle_every) return result(Search::kNone, SearchReason::kIdle);
    return result(Search::kFull, full_reason);
  }

  /// True when a tag of the last frame that its image velocity keeps wholly inside the frame is not among this
  /// frame's detections. One that it takes over the edge has left the view: a full scan would not find it.
  bool lostTagInView(std::int64_t capture_us, int width, int height) const {
    const double dt_s = 1e-6 * static_cast<double>(capture_us - seen_capture_us_);
    for (const tags::SeenTag& t : seen_) {
      const tags::SeenTag e = tags::extrapolated(t, dt_s);
      if (e.x0_px < 0 || e.y0_px < 0 || e.x1_px > width || e.y1_px > height) continue;
      bool found = false;
      for (const tags::TagDetection& d : detections_) found = found || d.id == t.id;
      if (!found) return true;
    }
    return false;
  }

  /// This frame's detections as SeenTags (boxes, and velocities from the frame before), for the next frame.
  void rememberSeenTags(std::int64_t capture_us) {
    std::swap(seen_, seen_before_);
    tags::trackSeenTags(detections_.span(), seen_before_.span(),
                        1e-6 * static_cast<double>(capture_us - seen_capture_us_), kMaxVelocityAge_s, seen_);
    seen_capture_us_ = capture_us;
  }

  /// Another camera's pose goes through two mountings (its T_robot_camera and ours) and may be a lone tag's:
  /// its regions get twice the margins.
  static constexpr double kSharedPoseMarginScale = 2.0;

  bool predictRegions(const geo::Pose3d& T_field_robot, int width, int height, double margin_scale = 1.0) {
    tags::RoiConfig roi = config_.roi;
    roi.margin *= margin_scale;
    roi.min_margin_px = static_cast<int>(roi.min_margin_px * margin_scale);
    return tags::predictTagRegions(intrinsics_, T_field_robot * T_robot_camera_, *layout_, config_.estimator.tag_size_m,
                                   width, height, roi, regions_);
  }

  /// The luma plane, or the frame converted to gray in the preallocated buffer.
  Expected<GrayView> grayOf(const PlaneSet& planes) {
    switch (planes.format) {
      case PixelFormat::kGray8:
      case PixelFormat::kNv12:
      case PixelFormat::kI420: {
        const GrayView y = planes.luma();
        if (y.empty()) return fail(Errc::kBadInput, "frame has an empty luma plane");
        return y;
      }
      case PixelFormat::kBgr8:
      case PixelFormat::kYuyv: {
        const int w = planes.width_px, h = planes.height_px;
        if (planes.plane_count < 1 || planes.planes[0].empty() || planes.planes[0].width() < 2 * w) {
          return std::unexpected(makeError(Errc::kBadInput, "frame plane is narrower than its pixel format needs",
                                           "plane %d bytes wide for %d pixels", planes.planes[0].width(), w));
        }
        if (static_cast<std::size_t>(w) * static_cast<std::size_t>(h) > gray_capacity_px_) {
          return std::unexpected(makeError(Errc::kCapacity, "frame larger than the tag pipeline's gray buffer",
                                           "frame %dx%d", w, h));
        }
        const GrayView src = planes.planes[0];
        if (planes.format == PixelFormat::kBgr8) {
          const cv::Mat bgr(h, w, CV_8UC3, const_cast<std::uint8_t*>(src.data()), static_cast<std::size_t>(src.strideBytes()));
          cv::Mat dst(h, w, CV_8UC1, gray_.data());
          cv::cvtColor(bgr, dst, cv::COLOR_BGR2GRAY);  // dst has the right size and type: no reallocation
        } else {
          for (int y = 0; y < h; ++y) {
            const std::uint8_t* s = src.row(y);
            std::uint8_t* d = gray_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
            for (int x = 0; x < w; ++x) d[x] = s[2 * x];  // Y0 U Y1 V: luma at even bytes
          }
        }
        return GrayView(gray_.data(), w, h);
      }
      case PixelFormat::kMjpeg: break;
    }
    return fail(Errc::kUnsupported, "the tags pipeline needs decoded frames (gray, NV12, I420, YUYV or BGR)");
  }

  std::string camera_name_;
  geo::CameraIntrinsics intrinsics_;
  geo::Pose3d T_robot_camera_;
  const geo::FieldLayout* layout_;
  bool calibrated_;
  TagPipelineConfig config_;
  tags::TagDetector detector_;
  FixedVector<tags::TagDetection> detections_;
  FixedVector<tags::TagObservation> observations_;
  tags::CameraTags view_;  // this frame's observations, for the daemon's fusion (empty until solved)
  tags::FieldSolver solver_;
  FixedVector<PixelRect> regions_;
  /// A velocity from frames further apart than this (a frame skipped, a camera stalled) is not used.
  static constexpr double kMaxVelocityAge_s = 0.2;
  FixedVector<tags::SeenTag> seen_;         // the last frame's detections (rememberSeenTags)
  FixedVector<tags::SeenTag> seen_before_;  // the frame's before that, for the velocities
  std::int64_t seen_capture_us_ = 0;        // capture time of seen_'s frame
  int shared_misses_ = 0;              // frames in a row whose shared-pose regions found no tag
  int empty_full_scans_ = 0;           // full scans in a row that found no tag (roi_idle_every)
  int frames_since_full_ = 0;  // frames searched by regions, or not searched, since the last full scan
  Search search_ = Search::kFull;  // this frame's; with kRegions, regions_ holds the regions searched
  SearchReason search_reason_ = SearchReason::kRoiOff;
  FixedVector<tags::AimSolution> aims_;
  tags::DetectionCounts counts_{};
  tags::FieldPose field_{};
  std::vector<std::uint8_t> gray_;
  std::size_t gray_capacity_px_ = 0;
  bool last_valid_ = false;
  RobotInputs robot_;  // from the daemon before each frame (setRobotInputs)
  geo::Pose3d last_T_field_robot_;
  std::int64_t last_capture_us_ = 0;
  int frame_width_px_ = 0;
  int frame_height_px_ = 0;
};

}  // namespace

nlohmann::json poseJson(const geo::Pose3d& T) {
  const auto q = T.quaternionWxyz();
  return {{"t", {T.t.x(), T.t.y(), T.t.z()}}, {"q", {q[0], q[1], q[2], q[3]}}};
}

Expected<TagPipelineConfig> parseTagPipelineConfig(const PipelineSetup& setup) {
  TagPipelineConfig c;
  if (setup.layout != nullptr) {
    auto family = tags::parseTagFamily(setup.layout->family);
    if (!family) {
      return std::unexpected(makeError(Errc::kInvalidConfig, "field layout names an unknown tag family (36h11 or 16h5)",
                                       "layout '%s': family '%s'", setup.layout->name.c_str(),
                                       setup.layout->family.c_str()));
    }
    c.detector.family = *family;
    if (setup.layout->tag_size_m != 0) c.estimator.tag_size_m = setup.layout->tag_size_m;
    if (setup.layout->name.find("2024") != std::string::npos) {
      c.aim_targets = {tags::speaker2024(false), tags::speaker2024(true)};
    }
  }
  for (const auto& [key, value] : setup.options) {
    double d = 0;
    int i = 0;
    bool b = false;
    auto& det = c.detector;
    auto& est = c.estimator;
    if (key == "family") {
      auto family = tags::parseTagFamily(value);
      if (!family) return badOptionValue("tags", key, value, "36h11 or 16h5");
      det.family = *family;
    } else if (key == "bits_corrected") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 0..3");
      det.bits_corrected = i;
    } else if (key == "threads") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer >= 1");
      det.threads = i;
    } else if (key == "decimate") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number >= 1");
      det.decimate = static_cast<float>(d);
    } else if (key == "sigma") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number >= 0 (pixels)");
      det.sigma = static_cast<float>(d);
    } else if (key == "refine_edges") {
      if (!parseOptionBool(value, b)) return badOptionValue("tags", key, value, "true or false");
      det.refine_edges = b;
    } else if (key == "sharpening") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number >= 0");
      det.sharpening = d;
    } else if (key == "max_hamming") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 0..bits_corrected");
      det.max_hamming = i;
    } else if (key == "min_decision_margin") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number");
      det.min_decision_margin = static_cast<float>(d);
    } else if (key == "edge_margin_px") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number >= 0 (pixels)");
      det.edge_margin_px = d;
    } else if (key == "capacity") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 1..4096");
      det.capacity = i;
    } else if (key == "tag_size_m") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number > 0 (metres)");
      est.tag_size_m = d;
    } else if (key == "ambiguity_threshold") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number in (0, 1]");
      est.ambiguity_threshold = d;
    } else if (key == "gyro_max_disagreement_deg") {
      if (!parseOptionNumber(value, d) || !(d > 0 && d <= 180))
        return badOptionValue("tags", key, value, "degrees in (0, 180]");
      est.gyro_max_disagreement_rad = d * geo::kRadPerDeg;
    } else if (key == "gyro_constrained") {
      if (!parseOptionBool(value, est.gyro_constrained)) return badOptionValue("tags", key, value, "true or false");
    } else if (key == "gyro_constrained_max_rms_px") {
      if (!parseOptionNumber(value, d) || !(d > 0 && d <= 100))
        return badOptionValue("tags", key, value, "pixels in (0, 100]");
      est.gyro_constrained_max_rms_px = d;
    } else if (key == "huber_px") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number > 0 (pixels)");
      est.solver.huber_px = d;
    } else if (key == "corner_sigma_px") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number > 0 (pixels)");
      est.solver.corner_sigma_px = d;
    } else if (key == "outlier_tag_px") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number > 0 (pixels)");
      est.solver.outlier_tag_px = d;
    } else if (key == "filter_by_layout") {
      if (!parseOptionBool(value, b)) return badOptionValue("tags", key, value, "true or false");
      c.filter_by_layout = b;
    } else if (key == "prior_max_age_s") {
      if (!parseOptionNumber(value, d) || d < 0) return badOptionValue("tags", key, value, "a number >= 0 (seconds)");
      c.prior_max_age_s = d;
    } else if (key == "roi") {
      if (!parseOptionBool(value, b)) return badOptionValue("tags", key, value, "true or false");
      c.roi.enabled = b;
    } else if (key == "roi_full_every") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 1..1000 (frames)");
      c.roi.full_every = i;
    } else if (key == "roi_margin") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number 0..10 (fraction of the tag's size)");
      c.roi.margin = d;
    } else if (key == "roi_min_margin_px") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 0..1000 (pixels)");
      c.roi.min_margin_px = i;
    } else if (key == "roi_decimate") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "a number >= 1");
      c.roi.decimate = static_cast<float>(d);
    } else if (key == "roi_max_regions") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 1..64");
      c.roi.max_regions = i;
    } else if (key == "roi_min_tag_px") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 0..1000");
      c.roi.min_tag_px = i;
    } else if (key == "roi_idle_every") {
      if (!parseOptionNumber(value, i)) return badOptionValue("tags", key, value, "an integer 1..1000");
      c.roi.idle_every = i;
    } else if (key == "roi_shared_pose") {
      if (!parseOptionBool(value, b)) return badOptionValue("tags", key, value, "true or false");
      c.roi.shared_pose = b;
    } else if (key == "roi_skip_max_age_s") {
      if (!parseOptionNumber(value, d)) return badOptionValue("tags", key, value, "seconds 0..10");
      c.roi.skip_max_age_s = d;
    } else if (key == "aim") {
      c.aim_targets.clear();
      if (value == "none") continue;
      std::size_t start = 0;
      while (start <= value.size()) {
        const std::size_t comma = value.find(',', start);
        const std::string item = value.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        if (item == "speaker_blue") {
          c.aim_targets.push_back(tags::speaker2024(false));
        } else if (item == "speaker_red") {
          c.aim_targets.push_back(tags::speaker2024(true));
        } else {
          return badOptionValue("tags", key, value, "none, or a comma list of speaker_blue, speaker_red");
        }
        if (comma == std::string::npos) break;
        start = comma + 1;
      }
    } else {
      return std::unexpected(makeError(Errc::kInvalidConfig, "unknown tags option", "tags.%s (see docs/TAGS.md)",
                                       key.c_str()));
    }
  }
  if (auto s = tags::validate(c.detector); !s) return std::unexpected(s.error());
  if (auto s = tags::validate(c.roi); !s) return std::unexpected(s.error());
  if (auto s = tags::validate(c.estimator); !s) {
    Error e = s.error();
    if (!(c.estimator.tag_size_m > 0)) {
      e = makeError(Errc::kInvalidConfig, "tags.tag_size_m must be > 0 (the tag's outer black-border edge, metres)",
                    "%g", c.estimator.tag_size_m);
    }
    return std::unexpected(e);
  }
  return c;
}

Expected<std::unique_ptr<FramePipeline>> makeTagPipeline(const PipelineSetup& setup) {
  auto config = parseTagPipelineConfig(setup);
  if (!config) return std::unexpected(config.error());
  const auto& k = setup.intrinsics;
  if (k.width_px < 0 || k.height_px < 0 || (k.fx > 0) != (k.width_px > 0) || !std::isfinite(k.fx) || k.fx < 0) {
    return std::unexpected(makeError(Errc::kInvalidConfig, "camera intrinsics are inconsistent for the tags pipeline",
                                     "camera '%s': %dx%d, fx %g", setup.camera_name.c_str(), k.width_px, k.height_px, k.fx));
  }
  auto detector = tags::TagDetector::create(config->detector);
  if (!detector) return std::unexpected(detector.error());
  // The one large allocation of the pipeline, said once at start-up (made by the first camera only).
  std::fprintf(stderr, "[fovea] tags on '%s': %s, %d bits corrected: quick-decode table %.1f MiB, shared by every camera\n",
               setup.camera_name.c_str(), std::string(tags::familyName(config->detector.family)).c_str(),
               config->detector.bits_corrected,
               static_cast<double>(tags::quickDecodeTableBytes(config->detector.family, config->detector.bits_corrected)) /
                   (1024.0 * 1024.0));
  return std::make_unique<TagPipeline>(setup, std::move(*config), std::move(*detector));
}

}  // namespace fovea::fw
