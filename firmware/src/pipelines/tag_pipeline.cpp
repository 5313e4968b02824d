// The "tags" FramePipeline: gray (or BGR/YUYV converted once into a preallocated buffer) frames in, detections,
// per-tag poses, the field pose and aiming out; options from --set tags.<key>=<value>.
#include "pipelines/tag_pipeline.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <string>

#include "fovea/algo/geometry/conventions.hpp"

namespace fovea::fw {
namespace {

std::unexpected<Error> badValue(const std::string& key, const std::string& value, const char* expected) {
  return std::unexpected(makeError(Errc::kInvalidConfig, "bad value for a tags option", "tags.%s=%s: expected %s",
                                   key.c_str(), value.c_str(), expected));
}

bool parseDouble(const std::string& text, double& out) {
  const char* first = text.data();
  const char* last = text.data() + text.size();
  const auto res = std::from_chars(first, last, out);
  return res.ec == std::errc() && res.ptr == last && std::isfinite(out);
}

bool parseInt(const std::string& text, int& out) {
  const char* first = text.data();
  const char* last = text.data() + text.size();
  const auto res = std::from_chars(first, last, out);
  return res.ec == std::errc() && res.ptr == last;
}

bool parseBool(const std::string& text, bool& out) {
  if (text == "true" || text == "1" || text == "on") {
    out = true;
    return true;
  }
  if (text == "false" || text == "0" || text == "off") {
    out = false;
    return true;
  }
  return false;
}

/// Largest frame the conversion buffer holds when the camera has no calibration to give its size.
constexpr int kMaxUncalibratedWidth = 1920;
constexpr int kMaxUncalibratedHeight = 1200;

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
    field_ = {};
    aims_.clear();
    counts_ = {};
    auto gray = grayOf(frame.planes);
    if (!gray) return std::unexpected(gray.error());
    if (calibrated_ && (gray->width() != intrinsics_.width_px || gray->height() != intrinsics_.height_px)) {
      return std::unexpected(makeError(Errc::kBadInput,
                                       "frame size differs from the camera calibration's resolution (recalibrate "
                                       "or use a calibration made at this size)",
                                       "camera '%s': frame %dx%d, calibration %dx%d", camera_name_.c_str(),
                                       gray->width(), gray->height(), intrinsics_.width_px, intrinsics_.height_px));
    }
    zarray_t* raw = detector_.detectRaw(*gray);
    detector_.collect(raw, gray->width(), gray->height(), config_.filter_by_layout ? layout_ : nullptr, detections_,
                      counts_);
    tags::TagDetector::release(raw);
    if (!calibrated_) return {};
    tags::solveTagPoses(intrinsics_, detections_.span(), layout_, config_.estimator.tag_size_m, observations_);
    if (layout_ != nullptr) {
      tags::PosePrior prior;
      if (last_valid_ && frame.info.capture_us - last_capture_us_ <= static_cast<std::int64_t>(config_.prior_max_age_s * 1e6)) {
        prior.has_last = true;
        prior.last_T_field_robot = last_T_field_robot_;
      }
      const tags::CameraTags view{&intrinsics_, T_robot_camera_, frame.info.capture_us, observations_.span()};
      field_ = solver_.solve(std::span<const tags::CameraTags>(&view, 1), config_.estimator, prior);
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
    out = nlohmann::json::object();
    nlohmann::json dets = nlohmann::json::array();
    for (std::size_t i = 0; i < detections_.size(); ++i) {
      const tags::TagDetection& d = detections_[i];
      nlohmann::json j = {{"id", d.id}, {"hamming", d.hamming}, {"decision_margin", d.decision_margin}};
      nlohmann::json corners = nlohmann::json::array();
      for (const auto& c : d.corners_px) corners.push_back({c.x(), c.y()});
      j["corners_px"] = corners;
      const tags::TagObservation* o = i < observations_.size() ? &observations_[i] : nullptr;
      if (o != nullptr && o->pose_valid) {
        j["T_camera_tag"] = poseJson(o->T_camera_tag);
        j["T_camera_tag_alt"] = poseJson(o->T_camera_tag_alt);
        j["ambiguity"] = o->ambiguity;
        j["reprojection_px"] = {o->ippe.error_px[0], o->ippe.error_px[1]};
        j["in_layout"] = o->field_tag != nullptr;
        j["used"] = o->used;
      } else {
        j["T_camera_tag"] = nullptr;
        j["ambiguity"] = nullptr;
      }
      dets.push_back(std::move(j));
    }
    out["detections"] = std::move(dets);
    if (field_.valid) {
      nlohmann::json f;
      f["T_field_camera"] = poseJson(field_.T_field_camera);
      f["T_field_robot"] = poseJson(field_.T_field_robot);
      nlohmann::json used = nlohmann::json::array();
      for (const auto& o : observations_) {
        if (o.used) used.push_back(o.det.id);
      }
      f["tags_used"] = std::move(used);
      f["tag_count"] = field_.tags_used;
      f["tags_dropped"] = field_.tags_dropped;
      f["robot_2d"] = {{"x_m", field_.robot_2d.x_m}, {"y_m", field_.robot_2d.y_m}, {"yaw_rad", field_.robot_2d.theta_rad}};
      f["rms_px"] = field_.rms_px;
      f["std_devs"] = {{"x_m", field_.std_devs.x_m},         {"y_m", field_.std_devs.y_m},
                       {"z_m", field_.std_devs.z_m},         {"roll_rad", field_.std_devs.roll_rad},
                       {"pitch_rad", field_.std_devs.pitch_rad}, {"yaw_rad", field_.std_devs.yaw_rad}};
      f["choice"] = tags::poseChoiceName(field_.choice);
      if (field_.has_alternative) {
        f["ambiguity"] = field_.ambiguity;
        f["T_field_robot_alt"] = poseJson(field_.T_field_robot_alt);
      }
      out["field_pose"] = std::move(f);
    } else {
      out["field_pose"] = nullptr;
    }
    nlohmann::json aims = nlohmann::json::array();
    for (std::size_t i = 0; i < aims_.size(); ++i) {
      const tags::AimSolution& a = aims_[i];
      if (a.source == tags::AimSource::kNone) {
        aims.push_back({{"target", config_.aim_targets[i].name}, {"source", nullptr}});
        continue;
      }
      nlohmann::json j = {{"target", config_.aim_targets[i].name},
                          {"source", a.source == tags::AimSource::kFieldPose ? "field_pose" : "tag"},
                          {"yaw_error_rad", a.yaw_error_rad},
                          {"distance_m", a.distance_m},
                          {"height_m", a.height_m}};
      if (a.source == tags::AimSource::kTagRelative) j["tag_id"] = a.tag_id;
      aims.push_back(std::move(j));
    }
    out["aim"] = std::move(aims);
    out["counts"] = {{"raw", counts_.raw},
                     {"kept", counts_.kept},
                     {"rejected_hamming", counts_.rejected_hamming},
                     {"rejected_margin", counts_.rejected_margin},
                     {"rejected_edge", counts_.rejected_edge},
                     {"rejected_unknown_id", counts_.rejected_unknown_id},
                     {"dropped_capacity", counts_.dropped_capacity}};
  }

  void configJson(nlohmann::json& out) const override {
    const auto& d = config_.detector;
    const auto& e = config_.estimator;
    out = {{"family", tags::familyName(d.family)},
           {"bits_corrected", d.bits_corrected},
           {"decode_table_mib", static_cast<double>(tags::quickDecodeTableBytes(d.family, d.bits_corrected)) / (1024.0 * 1024.0)},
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
           {"huber_px", e.solver.huber_px},
           {"corner_sigma_px", e.solver.corner_sigma_px},
           {"outlier_tag_px", e.solver.outlier_tag_px},
           {"filter_by_layout", config_.filter_by_layout},
           {"prior_max_age_s", config_.prior_max_age_s},
           {"calibrated", calibrated_},
           {"layout", layout_ != nullptr ? nlohmann::json(layout_->name) : nlohmann::json(nullptr)}};
    nlohmann::json targets = nlohmann::json::array();
    for (const auto& t : config_.aim_targets) targets.push_back(t.name);
    out["aim_targets"] = std::move(targets);
  }

 private:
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
  tags::FieldSolver solver_;
  FixedVector<tags::AimSolution> aims_;
  tags::DetectionCounts counts_{};
  tags::FieldPose field_{};
  std::vector<std::uint8_t> gray_;
  std::size_t gray_capacity_px_ = 0;
  bool last_valid_ = false;
  geo::Pose3d last_T_field_robot_;
  std::int64_t last_capture_us_ = 0;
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
      if (!family) return badValue(key, value, "36h11 or 16h5");
      det.family = *family;
    } else if (key == "bits_corrected") {
      if (!parseInt(value, i)) return badValue(key, value, "an integer 0..3");
      det.bits_corrected = i;
    } else if (key == "threads") {
      if (!parseInt(value, i)) return badValue(key, value, "an integer >= 1");
      det.threads = i;
    } else if (key == "decimate") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number >= 1");
      det.decimate = static_cast<float>(d);
    } else if (key == "sigma") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number >= 0 (pixels)");
      det.sigma = static_cast<float>(d);
    } else if (key == "refine_edges") {
      if (!parseBool(value, b)) return badValue(key, value, "true or false");
      det.refine_edges = b;
    } else if (key == "sharpening") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number >= 0");
      det.sharpening = d;
    } else if (key == "max_hamming") {
      if (!parseInt(value, i)) return badValue(key, value, "an integer 0..bits_corrected");
      det.max_hamming = i;
    } else if (key == "min_decision_margin") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number");
      det.min_decision_margin = static_cast<float>(d);
    } else if (key == "edge_margin_px") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number >= 0 (pixels)");
      det.edge_margin_px = d;
    } else if (key == "capacity") {
      if (!parseInt(value, i)) return badValue(key, value, "an integer 1..4096");
      det.capacity = i;
    } else if (key == "tag_size_m") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number > 0 (metres)");
      est.tag_size_m = d;
    } else if (key == "ambiguity_threshold") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number in (0, 1]");
      est.ambiguity_threshold = d;
    } else if (key == "huber_px") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number > 0 (pixels)");
      est.solver.huber_px = d;
    } else if (key == "corner_sigma_px") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number > 0 (pixels)");
      est.solver.corner_sigma_px = d;
    } else if (key == "outlier_tag_px") {
      if (!parseDouble(value, d)) return badValue(key, value, "a number > 0 (pixels)");
      est.solver.outlier_tag_px = d;
    } else if (key == "filter_by_layout") {
      if (!parseBool(value, b)) return badValue(key, value, "true or false");
      c.filter_by_layout = b;
    } else if (key == "prior_max_age_s") {
      if (!parseDouble(value, d) || d < 0) return badValue(key, value, "a number >= 0 (seconds)");
      c.prior_max_age_s = d;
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
          return badValue(key, value, "none, or a comma list of speaker_blue, speaker_red");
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
  // The one large allocation of the pipeline, said once at start-up.
  std::fprintf(stderr, "[fovea] tags on '%s': %s, %d bits corrected: quick-decode table %.1f MiB\n",
               setup.camera_name.c_str(), std::string(tags::familyName(config->detector.family)).c_str(),
               config->detector.bits_corrected,
               static_cast<double>(tags::quickDecodeTableBytes(config->detector.family, config->detector.bits_corrected)) /
                   (1024.0 * 1024.0));
  return std::make_unique<TagPipeline>(setup, std::move(*config), std::move(*detector));
}

}  // namespace fovea::fw
