// truth.json and trajectory.tum of simulated recordings: writing, and reading with path-naming errors.
#include "fovea/hal/recording_truth.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "fovea/hal/recording.hpp"

namespace fovea::hal {
namespace {

json::Json vec2(const geo::Vec2<double>& v) { return json::Json::array({v.x(), v.y()}); }

json::Json ellipseJson(const TruthEllipse& e) {
  return {{"center_px", vec2(e.center_px)}, {"axes_px", {e.major_px, e.minor_px}}, {"angle_rad", e.angle_rad}};
}

Status readVec(const json::Where& where, std::string_view key, double* out, std::size_t n) {
  auto array = where.array(key);
  if (!array) return std::unexpected(array.error());
  if (array->node().size() != n) return std::unexpected(where.errorAt(key, "wrong number of elements"));
  for (std::size_t i = 0; i < n; ++i) {
    const auto& v = array->node()[i];
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      return std::unexpected(array->element(i).error("expected a finite number"));
    }
    out[i] = v.get<double>();
  }
  return {};
}

Expected<TruthEllipse> readEllipse(const json::Where& where) {
  TruthEllipse e;
  double c[2], axes[2];
  FOVEA_TRY(readVec(where, "center_px", c, 2));
  FOVEA_TRY(readVec(where, "axes_px", axes, 2));
  auto angle = where.number("angle_rad");
  if (!angle) return std::unexpected(angle.error());
  e.center_px = {c[0], c[1]};
  e.major_px = axes[0];
  e.minor_px = axes[1];
  e.angle_rad = *angle;
  return e;
}

Expected<geo::Pose3d> readPose(const json::Where& where, std::string_view key) {
  auto member = where.member(key);
  if (!member) return std::unexpected(member.error());
  return poseFromJson(*member);
}

Expected<TruthTag> readTag(const json::Where& w) {
  TruthTag tag;
  auto id = w.integer("id");
  if (!id) return std::unexpected(id.error());
  tag.id = static_cast<int>(*id);
  auto corners = w.array("corners_px");
  if (!corners) return std::unexpected(corners.error());
  if (corners->node().size() != 4) return std::unexpected(w.errorAt("corners_px", "expected 4 corners"));
  for (std::size_t i = 0; i < 4; ++i) {
    const json::Where c = corners->element(i);
    if (!c.node().is_array() || c.node().size() != 2 || !c.node()[0].is_number() || !c.node()[1].is_number()) {
      return std::unexpected(c.error("expected [x, y]"));
    }
    tag.corners_px[i] = {c.node()[0].get<double>(), c.node()[1].get<double>()};
  }
  double center[2];
  FOVEA_TRY(readVec(w, "center_px", center, 2));
  tag.center_px = {center[0], center[1]};
  auto pose = readPose(w, "T_camera_tag");
  if (!pose) return std::unexpected(pose.error());
  tag.T_camera_tag = *pose;
  auto distance = w.number("distance_m");
  if (!distance) return std::unexpected(distance.error());
  tag.distance_m = *distance;
  auto in_image = w.boolean("in_image");
  if (!in_image) return std::unexpected(in_image.error());
  tag.in_image = *in_image;
  auto occluded = w.number("occluded_fraction");
  if (!occluded) return std::unexpected(occluded.error());
  tag.occluded_fraction = *occluded;
  return tag;
}

Expected<TruthNote> readNote(const json::Where& w) {
  TruthNote note;
  auto id = w.integer("id");
  if (!id) return std::unexpected(id.error());
  note.id = static_cast<int>(*id);
  double f[3];
  FOVEA_TRY(readVec(w, "field_m", f, 3));
  note.field_m = {f[0], f[1], f[2]};
  const char* keys[] = {"x_m", "y_m", "distance_m", "bearing_rad"};
  double* values[] = {&note.x_m, &note.y_m, &note.distance_m, &note.bearing_rad};
  for (int i = 0; i < 4; ++i) {
    auto v = w.number(keys[i]);
    if (!v) return std::unexpected(v.error());
    *values[i] = *v;
  }
  double c[2];
  FOVEA_TRY(readVec(w, "center_px", c, 2));
  note.center_px = {c[0], c[1]};
  auto outer = w.object("ellipse_outer");
  if (!outer) return std::unexpected(outer.error());
  auto e1 = readEllipse(*outer);
  if (!e1) return std::unexpected(e1.error());
  note.ellipse_outer = *e1;
  auto center = w.object("ellipse_center");
  if (!center) return std::unexpected(center.error());
  auto e2 = readEllipse(*center);
  if (!e2) return std::unexpected(e2.error());
  note.ellipse_center = *e2;
  auto in_image = w.boolean("in_image");
  if (!in_image) return std::unexpected(in_image.error());
  note.in_image = *in_image;
  auto occluded = w.number("occluded_fraction");
  if (!occluded) return std::unexpected(occluded.error());
  note.occluded_fraction = *occluded;
  return note;
}

}  // namespace

const FrameTruth* Truth::find(std::int64_t frame) const {
  const auto it = std::lower_bound(frames.begin(), frames.end(), frame,
                                   [](const FrameTruth& f, std::int64_t v) { return f.frame < v; });
  return it != frames.end() && it->frame == frame ? &*it : nullptr;
}

json::Json truthToJson(const Truth& truth) {
  json::Json notes_field = json::Json::array();
  for (const auto& n : truth.notes_field) notes_field.push_back({{"id", n.id}, {"x_m", n.x_m}, {"y_m", n.y_m}});
  json::Json frames = json::Json::array();
  for (const auto& f : truth.frames) {
    json::Json tags = json::Json::array();
    for (const auto& t : f.tags) {
      json::Json corners = json::Json::array();
      for (const auto& c : t.corners_px) corners.push_back(vec2(c));
      tags.push_back({{"id", t.id},
                      {"corners_px", corners},
                      {"center_px", vec2(t.center_px)},
                      {"T_camera_tag", poseToJson(t.T_camera_tag)},
                      {"distance_m", t.distance_m},
                      {"in_image", t.in_image},
                      {"occluded_fraction", t.occluded_fraction}});
    }
    json::Json notes = json::Json::array();
    for (const auto& n : f.notes) {
      notes.push_back({{"id", n.id},
                       {"field_m", {n.field_m.x(), n.field_m.y(), n.field_m.z()}},
                       {"x_m", n.x_m},
                       {"y_m", n.y_m},
                       {"distance_m", n.distance_m},
                       {"bearing_rad", n.bearing_rad},
                       {"center_px", vec2(n.center_px)},
                       {"ellipse_outer", ellipseJson(n.ellipse_outer)},
                       {"ellipse_center", ellipseJson(n.ellipse_center)},
                       {"in_image", n.in_image},
                       {"occluded_fraction", n.occluded_fraction}});
    }
    frames.push_back({{"frame", f.frame},
                      {"file", f.file},
                      {"capture_us", f.capture_us},
                      {"time_us", f.time_us},
                      {"exposure_us", f.exposure_us},
                      {"gain", f.gain},
                      {"T_field_robot", poseToJson(f.T_field_robot)},
                      {"T_field_camera", poseToJson(f.T_field_camera)},
                      {"tags", tags},
                      {"notes", notes}});
  }
  return {{"format", "fovea-truth"},
          {"version", 1},
          {"generator", truth.generator},
          {"scene", truth.scene},
          {"path", truth.path},
          {"seed", truth.seed},
          {"camera", truth.camera},
          {"layout", {{"name", truth.layout_name}, {"family", truth.family}, {"tag_size_m", truth.tag_size_m}}},
          {"T_robot_camera", poseToJson(truth.T_robot_camera)},
          {"note_geometry",
           {{"outer_diameter_m", truth.note_outer_diameter_m},
            {"thickness_m", truth.note_thickness_m},
            {"center_height_m", truth.note_thickness_m / 2}}},
          {"notes_field", notes_field},
          {"frames", frames}};
}

Expected<Truth> parseTruth(const json::Json& document, std::string_view origin) {
  const json::Where root(origin, document);
  if (!document.is_object()) return std::unexpected(root.error("truth.json must be a JSON object"));
  auto format = root.string("format");
  if (!format) return std::unexpected(format.error());
  if (*format != "fovea-truth") return std::unexpected(root.errorAt("format", "not a fovea truth file"));
  auto version = root.integer("version");
  if (!version) return std::unexpected(version.error());
  if (*version != 1) return std::unexpected(root.errorAt("version", "unsupported truth.json version (this build reads 1)"));
  Truth truth;
  auto str = [&](const char* key, std::string& out) -> Status {
    auto v = root.stringOr(key, "");
    if (!v) return std::unexpected(v.error());
    out = *v;
    return {};
  };
  FOVEA_TRY(str("generator", truth.generator));
  FOVEA_TRY(str("scene", truth.scene));
  FOVEA_TRY(str("path", truth.path));
  FOVEA_TRY(str("camera", truth.camera));
  auto seed = root.integerOr("seed", 0);
  if (!seed) return std::unexpected(seed.error());
  truth.seed = static_cast<std::uint64_t>(*seed);
  if (root.has("layout")) {
    auto layout = root.object("layout");
    if (!layout) return std::unexpected(layout.error());
    auto name = layout->stringOr("name", "");
    auto family = layout->stringOr("family", "");
    auto size = layout->numberOr("tag_size_m", 0.0);
    if (!name) return std::unexpected(name.error());
    if (!family) return std::unexpected(family.error());
    if (!size) return std::unexpected(size.error());
    truth.layout_name = *name;
    truth.family = *family;
    truth.tag_size_m = *size;
  }
  if (root.has("T_robot_camera")) {
    auto pose = readPose(root, "T_robot_camera");
    if (!pose) return std::unexpected(pose.error());
    truth.T_robot_camera = *pose;
  }
  if (root.has("note_geometry")) {
    auto g = root.object("note_geometry");
    if (!g) return std::unexpected(g.error());
    auto outer = g->numberOr("outer_diameter_m", truth.note_outer_diameter_m);
    auto thick = g->numberOr("thickness_m", truth.note_thickness_m);
    if (!outer) return std::unexpected(outer.error());
    if (!thick) return std::unexpected(thick.error());
    truth.note_outer_diameter_m = *outer;
    truth.note_thickness_m = *thick;
  }
  if (root.has("notes_field")) {
    auto notes = root.array("notes_field");
    if (!notes) return std::unexpected(notes.error());
    for (std::size_t i = 0; i < notes->node().size(); ++i) {
      const json::Where n = notes->element(i);
      auto id = n.integer("id");
      auto x = n.number("x_m");
      auto y = n.number("y_m");
      if (!id) return std::unexpected(id.error());
      if (!x) return std::unexpected(x.error());
      if (!y) return std::unexpected(y.error());
      truth.notes_field.push_back({static_cast<int>(*id), *x, *y});
    }
  }
  auto frames = root.array("frames");
  if (!frames) return std::unexpected(frames.error());
  truth.frames.reserve(frames->node().size());
  for (std::size_t i = 0; i < frames->node().size(); ++i) {
    const json::Where w = frames->element(i);
    FrameTruth f;
    auto frame = w.integer("frame");
    if (!frame) return std::unexpected(frame.error());
    f.frame = *frame;
    if (!truth.frames.empty() && f.frame <= truth.frames.back().frame) {
      return std::unexpected(w.errorAt("frame", "frames must be in increasing frame order"));
    }
    auto file = w.stringOr("file", "");
    if (!file) return std::unexpected(file.error());
    f.file = *file;
    auto capture = w.integerOr("capture_us", 0);
    if (!capture) return std::unexpected(capture.error());
    f.capture_us = *capture;
    auto time = w.integerOr("time_us", f.capture_us);
    if (!time) return std::unexpected(time.error());
    f.time_us = *time;
    auto exposure = w.integerOr("exposure_us", 0);
    if (!exposure) return std::unexpected(exposure.error());
    f.exposure_us = static_cast<std::int32_t>(*exposure);
    auto gain = w.numberOr("gain", 0.0);
    if (!gain) return std::unexpected(gain.error());
    f.gain = static_cast<float>(*gain);
    auto robot = readPose(w, "T_field_robot");
    if (!robot) return std::unexpected(robot.error());
    f.T_field_robot = *robot;
    auto camera = readPose(w, "T_field_camera");
    if (!camera) return std::unexpected(camera.error());
    f.T_field_camera = *camera;
    auto tags = w.array("tags");
    if (!tags) return std::unexpected(tags.error());
    for (std::size_t j = 0; j < tags->node().size(); ++j) {
      auto tag = readTag(tags->element(j));
      if (!tag) return std::unexpected(tag.error());
      f.tags.push_back(*tag);
    }
    auto notes = w.array("notes");
    if (!notes) return std::unexpected(notes.error());
    for (std::size_t j = 0; j < notes->node().size(); ++j) {
      auto note = readNote(notes->element(j));
      if (!note) return std::unexpected(note.error());
      f.notes.push_back(*note);
    }
    truth.frames.push_back(std::move(f));
  }
  return truth;
}

Expected<Truth> readTruth(const std::string& path) {
  auto document = json::readFile(path);
  if (!document) return std::unexpected(document.error());
  return parseTruth(*document, path);
}

Status writeTruth(const std::string& path, const Truth& truth) {
  return writeTextFile(path, truthToJson(truth).dump(1) + "\n");
}

Status writeTrajectoryTum(const std::string& path, const Truth& truth) {
  std::string text = "# timestamp tx ty tz qx qy qz qw (T_field_camera, OpenCV camera axes; fovea sim truth)\n";
  char line[256];
  for (const auto& f : truth.frames) {
    const auto q = f.T_field_camera.quaternionWxyz();
    const auto& t = f.T_field_camera.t;
    std::snprintf(line, sizeof(line), "%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", static_cast<double>(f.time_us) * 1e-6,
                  t.x(), t.y(), t.z(), q[1], q[2], q[3], q[0]);
    text += line;
  }
  return writeTextFile(path, text);
}

}  // namespace fovea::hal
