// The "note" FramePipeline: BGR frames in, NoteResult out, options parsed from --set note.<key>=<value>.
#include "pipelines/note_pipeline.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <new>
#include <string>
#include <type_traits>

#include "pipelines/pipeline_options.hpp"

namespace fovea::fw {
namespace {

const char* methodName(note::PlacementMethod m) {
  switch (m) {
    case note::PlacementMethod::kRay: return "ray";
    case note::PlacementMethod::kSize: return "size";
    case note::PlacementMethod::kNone: return "none";
  }
  return "none";
}

nlohmann::json positionJson(const note::FloorPosition& p) {
  if (!p.valid) return nullptr;
  return {{"x_m", p.x_m}, {"y_m", p.y_m}, {"distance_m", p.distance_m}, {"bearing_rad", p.bearing_rad}};
}

// The snapshot is the NoteResult itself: fixed-size, no pointers, so a byte copy carries the whole frame's result.
static_assert(std::is_trivially_copyable_v<note::NoteResult>);
static_assert(std::is_trivially_destructible_v<note::NoteResult>);
static_assert(alignof(note::NoteResult) <= alignof(std::max_align_t));

class NotePipeline final : public FramePipeline {
 public:
  NotePipeline(note::NoteDetector detector, bool calibrated)
      : detector_(std::move(detector)), calibrated_(calibrated) {}

  [[nodiscard]] std::string_view name() const override { return "note"; }

  [[nodiscard]] Status process(const hal::Frame& frame) override {
    result_.count = 0;
    result_.best = -1;
    const PlaneSet& planes = frame.planes;
    if (planes.format != PixelFormat::kBgr8) {
      return std::unexpected(makeError(Errc::kUnsupported, "the note pipeline needs BGR frames (3 channels)",
                                       "got pixel format %d with %d plane(s)", static_cast<int>(planes.format),
                                       planes.plane_count));
    }
    const GrayView plane = planes.planes[0];
    if (planes.plane_count < 1 || plane.empty() || plane.width() != 3 * planes.width_px) {
      return std::unexpected(makeError(Errc::kBadInput, "BGR frame plane does not hold 3 bytes per pixel",
                                       "plane %d bytes wide for %d pixels", plane.width(), planes.width_px));
    }
    const BgrView bgr(reinterpret_cast<const Bgr8*>(plane.data()), planes.width_px, planes.height_px,
                      plane.strideBytes());
    return detector_.process(bgr, result_);
  }

  void resultJson(nlohmann::json& out) const override { noteResultJson(result_, out); }

  [[nodiscard]] std::size_t snapshotBytes() const override { return sizeof(note::NoteResult); }
  void snapshot(void* dst) const override { ::new (dst) note::NoteResult(result_); }
  void snapshotJson(const void* src, nlohmann::json& out) const override {
    noteResultJson(*std::launder(static_cast<const note::NoteResult*>(src)), out);
  }
  void fillPublished(nt4::CameraSnapshot& out) const override { notePublished(result_, out); }

  void configJson(nlohmann::json& out) const override {
    noteConfigJson(detector_.config(), out);
    out["calibrated"] = calibrated_;
  }

 private:
  note::NoteDetector detector_;
  note::NoteResult result_;
  bool calibrated_;
};

}  // namespace

Status applyNoteOptions(const std::vector<std::pair<std::string, std::string>>& options, note::Config& c) {
  std::vector<int> ints;
  std::vector<double> reals;
  bool cleared_exclusions = false;
  for (const auto& [raw_key, value] : options) {
    const std::string key = raw_key.rfind("note.", 0) == 0 ? raw_key.substr(5) : raw_key;
    const auto one_int = [&](int& field) -> Status {
      if (!parseOptionList(value, ints, 1)) return badOptionValue("note", key, value, "an integer");
      field = ints[0];
      return {};
    };
    const auto one_real = [&](double& field) -> Status {
      if (!parseOptionList(value, reals, 1)) return badOptionValue("note", key, value, "a number");
      field = reals[0];
      return {};
    };
    if (key == "hsv_low" || key == "hsv_high") {
      if (!parseOptionList(value, ints, 3)) return badOptionValue("note", key, value, "three integers H,S,V (H 0-179, S and V 0-255)");
      if (key == "hsv_low") {
        c.hsv.h_low = ints[0]; c.hsv.s_low = ints[1]; c.hsv.v_low = ints[2];
      } else {
        c.hsv.h_high = ints[0]; c.hsv.s_high = ints[1]; c.hsv.v_high = ints[2];
      }
    } else if (key == "blur") {
      if (value == "none") c.blur = note::BlurMode::kNone;
      else if (value == "majority") c.blur = note::BlurMode::kMajority;
      else if (value == "clean") c.blur = note::BlurMode::kClean;
      else return badOptionValue("note", key, value, "none, majority or clean");
    } else if (key == "ring_correction" || key == "reject_border") {
      bool& field = key == "ring_correction" ? c.ring_correction : c.reject_border;
      if (value == "true" || value == "1") field = true;
      else if (value == "false" || value == "0") field = false;
      else return badOptionValue("note", key, value, "true or false");
    } else if (key == "exclude_rect" || key == "exclude_poly") {
      // The first exclusion option replaces the board's list; later ones add to it.
      if (!cleared_exclusions) { c.exclusion_count = 0; cleared_exclusions = true; }
      if (c.exclusion_count >= note::kMaxExclusions) return badOptionValue("note", key, value, "at most 8 exclusion regions");
      note::ExclusionRegion region;
      if (key == "exclude_rect") {
        if (!parseOptionList(value, reals, 4) || reals[2] < 0 || reals[3] < 0) {
          return badOptionValue("note", key, value, "x,y,width,height in pixels (width and height >= 0)");
        }
        region = note::rectangleRegion(static_cast<float>(reals[0]), static_cast<float>(reals[1]),
                                       static_cast<float>(reals[2]), static_cast<float>(reals[3]));
      } else {
        if (!parseOptionList(value, reals, 0) || reals.size() % 2 != 0 || reals.size() < 6 ||
            reals.size() > 2 * note::ExclusionRegion::kMaxVertices) {
          return badOptionValue("note", key, value, "x0,y0,x1,y1,x2,y2,... (3 to 16 vertices, pixels)");
        }
        region.vertex_count = static_cast<int>(reals.size() / 2);
        for (std::size_t i = 0; i < reals.size(); ++i) region.xy[i] = static_cast<float>(reals[i]);
      }
      c.exclusions[c.exclusion_count++] = region;
    } else if (key == "width_px") { FOVEA_TRY(one_int(c.width_px));
    } else if (key == "height_px") { FOVEA_TRY(one_int(c.height_px));
    } else if (key == "downsample") { FOVEA_TRY(one_int(c.downsample));
    } else if (key == "blur_radius_px") { FOVEA_TRY(one_int(c.blur_radius_px));
    } else if (key == "open_iterations") { FOVEA_TRY(one_int(c.open_iterations));
    } else if (key == "close_iterations") { FOVEA_TRY(one_int(c.close_iterations));
    } else if (key == "min_area_px") { FOVEA_TRY(one_int(c.min_area_px));
    } else if (key == "blob_capacity") { FOVEA_TRY(one_int(c.blob_capacity));
    } else if (key == "boundary_capacity") { FOVEA_TRY(one_int(c.boundary_capacity));
    } else if (key == "max_notes") { FOVEA_TRY(one_int(c.max_notes));
    } else if (key == "max_area_fraction") { FOVEA_TRY(one_real(c.max_area_fraction));
    } else if (key == "min_axis_ratio") { FOVEA_TRY(one_real(c.min_axis_ratio));
    } else if (key == "max_axis_ratio") { FOVEA_TRY(one_real(c.max_axis_ratio));
    } else if (key == "max_tilt_rad") { FOVEA_TRY(one_real(c.max_tilt_rad));
    } else if (key == "min_inlier_fraction") { FOVEA_TRY(one_real(c.min_inlier_fraction));
    } else if (key == "min_coverage") { FOVEA_TRY(one_real(c.min_coverage));
    } else if (key == "max_runs_per_row") { FOVEA_TRY(one_real(c.max_runs_per_row));
    } else if (key == "min_ring_match") { FOVEA_TRY(one_real(c.min_ring_match));
    } else if (key == "max_range_m") { FOVEA_TRY(one_real(c.max_range_m));
    } else if (key == "inlier_tolerance") { FOVEA_TRY(one_real(c.inlier_tolerance));
    } else if (key == "min_fill") { FOVEA_TRY(one_real(c.min_fill));
    } else if (key == "max_fill") { FOVEA_TRY(one_real(c.max_fill));
    } else if (key == "max_size_ratio") { FOVEA_TRY(one_real(c.max_size_ratio));
    } else if (key == "split_min_explained") { FOVEA_TRY(one_real(c.split_min_explained));
    } else if (key == "note_outer_diameter_m") { FOVEA_TRY(one_real(c.note_outer_diameter_m));
    } else if (key == "note_center_height_m") { FOVEA_TRY(one_real(c.note_center_height_m));
    } else {
      return std::unexpected(makeError(Errc::kInvalidConfig, "unknown note option (see docs/NOTES.md)", "note.%s",
                                       key.c_str()));
    }
  }
  return {};
}

void noteResultJson(const note::NoteResult& r, nlohmann::json& out) {
  nlohmann::json notes = nlohmann::json::array();
  for (int i = 0; i < r.count; ++i) {
    const note::Note& n = r.notes[i];
    nlohmann::json j;
    if (n.position.valid) {
      j["x_m"] = n.position.x_m;
      j["y_m"] = n.position.y_m;
      j["distance_m"] = n.position.distance_m;
      j["bearing_rad"] = n.position.bearing_rad;
    } else {
      j["x_m"] = j["y_m"] = j["distance_m"] = j["bearing_rad"] = nullptr;
    }
    j["method"] = methodName(n.method);
    j["ray"] = positionJson(n.ray);
    j["seed"] = positionJson(n.seed);
    j["ellipse_px"] = {{"cx", n.ellipse.cx}, {"cy", n.ellipse.cy}, {"a", n.ellipse.a}, {"b", n.ellipse.b},
                       {"angle_rad", n.ellipse.angle_rad}};
    j["area_px"] = n.area_px;
    j["score"] = n.score;
    j["shape"] = {{"axis_ratio", n.shape.axis_ratio}, {"inlier_fraction", n.shape.inlier_fraction},
                  {"coverage", n.shape.coverage}, {"fill", n.shape.fill}, {"ring_match", n.shape.ring_match}};
    notes.push_back(std::move(j));
  }
  out = nlohmann::json::object();
  out["notes"] = std::move(notes);
  out["best"] = r.best >= 0 ? nlohmann::json(r.best) : nlohmann::json(nullptr);
  out["candidates"] = r.candidates;
  out["dropped_notes"] = r.dropped_notes;
  out["blobs"] = {{"components", r.blobs.components}, {"too_small", r.blobs.too_small},
                  {"dropped_full", r.blobs.dropped_full}};
  const auto& x = r.rejected;
  out["rejected"] = {{"border", x.border}, {"area", x.area},   {"fit", x.fit},           {"axis_ratio", x.axis_ratio},
                     {"tilt", x.tilt},     {"inliers", x.inliers}, {"coverage", x.coverage}, {"fill", x.fill},
                     {"runs", x.runs},     {"ring", x.ring},   {"range", x.range},       {"size", x.size},
                     {"split", x.split}};
}

void notePublished(const note::NoteResult& r, nt4::CameraSnapshot& out) {
  // Only placed notes go out: a robot cannot drive to a note without a floor position (no calibration).
  std::uint8_t n = 0;
  for (int i = 0; i < r.count && n < nt4::CameraSnapshot::kMaxNotes; ++i) {
    const note::Note& note = r.notes[i];
    if (!note.position.valid) continue;
    nt4::NoteObservation& o = out.notes[n++];
    o.x_m = note.position.x_m;
    o.y_m = note.position.y_m;
    o.distance_m = note.position.distance_m;
    o.bearing_rad = note.position.bearing_rad;
    o.score = note.score;
  }
  for (std::size_t i = n; i < out.notes.size(); ++i) out.notes[i] = {};
  out.note_count = n;
}

void noteConfigJson(const note::Config& c, nlohmann::json& out) {
  out = nlohmann::json::object();
  out["width_px"] = c.width_px;
  out["height_px"] = c.height_px;
  out["hsv_low"] = {c.hsv.h_low, c.hsv.s_low, c.hsv.v_low};
  out["hsv_high"] = {c.hsv.h_high, c.hsv.s_high, c.hsv.v_high};
  out["downsample"] = c.downsample;
  out["blur"] = c.blur == note::BlurMode::kMajority ? "majority" : c.blur == note::BlurMode::kClean ? "clean" : "none";
  out["blur_radius_px"] = c.blur_radius_px;
  out["open_iterations"] = c.open_iterations;
  out["close_iterations"] = c.close_iterations;
  nlohmann::json ex = nlohmann::json::array();
  for (int i = 0; i < c.exclusion_count; ++i) {
    nlohmann::json poly = nlohmann::json::array();
    for (int v = 0; v < c.exclusions[i].vertex_count; ++v) {
      poly.push_back({c.exclusions[i].xy[2 * v], c.exclusions[i].xy[2 * v + 1]});
    }
    ex.push_back(std::move(poly));
  }
  out["exclusions"] = std::move(ex);
  out["min_area_px"] = c.min_area_px;
  out["max_area_fraction"] = c.max_area_fraction;
  out["min_axis_ratio"] = c.min_axis_ratio;
  out["max_axis_ratio"] = c.max_axis_ratio;
  out["max_tilt_rad"] = c.max_tilt_rad;
  out["min_inlier_fraction"] = c.min_inlier_fraction;
  out["min_coverage"] = c.min_coverage;
  out["max_runs_per_row"] = c.max_runs_per_row;
  out["min_ring_match"] = c.min_ring_match;
  out["max_range_m"] = c.max_range_m;
  out["inlier_tolerance"] = c.inlier_tolerance;
  out["min_fill"] = c.min_fill;
  out["max_fill"] = c.max_fill;
  out["reject_border"] = c.reject_border;
  out["blob_capacity"] = c.blob_capacity;
  out["boundary_capacity"] = c.boundary_capacity;
  out["max_notes"] = c.max_notes;
  out["ring_correction"] = c.ring_correction;
  out["note_outer_diameter_m"] = c.note_outer_diameter_m;
  out["note_center_height_m"] = c.note_center_height_m;
  out["max_size_ratio"] = c.max_size_ratio;
  out["split_min_explained"] = c.split_min_explained;
}

Expected<std::unique_ptr<FramePipeline>> makeNotePipeline(const PipelineSetup& setup) {
  note::Config config;
  const bool calibrated = setup.intrinsics.fx > 0 && setup.intrinsics.width_px > 0;
  if (calibrated) {
    config.width_px = setup.intrinsics.width_px;
    config.height_px = setup.intrinsics.height_px;
  }
  FOVEA_TRY(applyNoteOptions(setup.options, config));
  note::CameraGeometry camera;
  if (calibrated) {
    camera.intrinsics = setup.intrinsics;
    camera.T_robot_camera = setup.T_robot_camera;
  }
  auto detector = note::NoteDetector::make(config, camera);
  if (!detector) return std::unexpected(detector.error());
  return std::unique_ptr<FramePipeline>(std::make_unique<NotePipeline>(std::move(*detector), calibrated));
}

}  // namespace fovea::fw
