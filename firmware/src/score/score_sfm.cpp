// Scoring SfM: absolute trajectory error of T_map_camera after a Sim(3) alignment to truth (Umeyama 1991), one
// alignment per map. A map reset (a new map_id) starts a new frame and a new scale, so one alignment over the
// frames of two maps would fit neither and report an error that belongs to no map. Frames whose scale is
// "metric" are scored a second time with no alignment at all: their T_field_camera against the truth, which is
// what the robot is told (the map -> field similarity is fovea's own, fitted from tag poses).
#include <cmath>
#include <map>
#include <numbers>

#include "fovea/algo/sfm/evaluation.hpp"
#include "score/score.hpp"

namespace fovea::fw::score {
namespace {

struct MapFrames {
  std::vector<Eigen::Vector3d> estimated, truth;
};

}  // namespace

PipelineScore scoreSfm(const ScoreInput& input) {
  PipelineScore s;
  int frames = 0, keyframes = 0, with_pose = 0, metric = 0;
  std::map<int, MapFrames> maps;  // by map_id, in id order
  std::vector<double> field_t_m, field_r_deg;  // metric frames' T_field_camera against truth, unaligned
  for (const auto& f : input.frames) {
    const Json& r = *f.result;
    if (!r.contains("sfm") || !r["sfm"].is_object() || r["sfm"].contains("error")) continue;
    ++frames;
    const Json& sfm = r["sfm"];
    if (sfm.contains("keyframe") && sfm["keyframe"].is_boolean() && sfm["keyframe"].get<bool>()) ++keyframes;
    geo::Pose3d T;
    if (sfm.contains("T_map_camera") && readPose(sfm["T_map_camera"], T)) {
      const int map_id = sfm.contains("map_id") && sfm["map_id"].is_number_integer() ? sfm["map_id"].get<int>() : 0;
      MapFrames& m = maps[map_id];
      m.estimated.push_back(T.t);
      m.truth.push_back(f.truth->T_field_camera.t);
      ++with_pose;
    }
    if (sfm.contains("scale") && sfm["scale"] == "metric") {
      ++metric;
      geo::Pose3d T_field_camera;
      if (sfm.contains("T_field_camera") && readPose(sfm["T_field_camera"], T_field_camera)) {
        field_t_m.push_back((T_field_camera.t - f.truth->T_field_camera.t).norm());
        field_r_deg.push_back(geo::rotationDistanceRad(T_field_camera, f.truth->T_field_camera) * 180 / std::numbers::pi);
      }
    }
  }
  if (frames == 0) {
    s.reason = "no frame line has an sfm object (pipeline not run, not in this build, or failed on every frame)";
    return s;
  }
  s.scored = true;
  s.metrics["frames"] = frames;
  s.metrics["keyframes"] = keyframes;
  s.metrics["frames_with_pose"] = with_pose;
  s.metrics["maps"] = maps.size();
  std::vector<double> errors;
  double sq = 0, largest_scale = 0;
  std::size_t largest = 0;
  Json per_map = Json::array();
  for (const auto& [map_id, m] : maps) {
    // Umeyama (1991), "Least-squares estimation of transformation parameters between two point patterns": the
    // similarity truth ~ c R est + t minimising the squared error (sfm-score's alignment, without its trimming).
    const auto fit = sfm::umeyama(m.estimated, m.truth, {}, true);
    const int n = static_cast<int>(m.estimated.size());
    if (!fit) {
      s.not_scored.push_back("trajectory error: map " + std::to_string(map_id) + " has " + std::to_string(n) +
                             " frame(s) with T_map_camera: " + fit.error().message + "; its frames are not in ate_rmse_m");
      continue;
    }
    double map_sq = 0;
    for (int i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const double e = (*fit * m.estimated[ui] - m.truth[ui]).norm();
      errors.push_back(e);
      map_sq += e * e;
    }
    sq += map_sq;
    if (static_cast<std::size_t>(n) > largest) {
      largest = static_cast<std::size_t>(n);
      largest_scale = fit->scale;
    }
    per_map.push_back({{"map_id", map_id}, {"frames_with_pose", n}, {"ate_rmse_m", std::sqrt(map_sq / n)}, {"scale", fit->scale}});
  }
  s.metrics["per_map"] = per_map;
  s.metrics["frames_metric"] = metric;
  if (!field_t_m.empty()) {
    const Json t = summaryStats(field_t_m), r = summaryStats(field_r_deg);
    double field_sq = 0;
    for (const double e : field_t_m) field_sq += e * e;
    s.metrics["field_pose"] = {{"frames", field_t_m.size()},
                               {"rmse_m", std::sqrt(field_sq / static_cast<double>(field_t_m.size()))},
                               {"median_m", t["median"]},
                               {"max_m", t["max"]},
                               {"median_rotation_deg", r["median"]},
                               {"max_rotation_deg", r["max"]}};
  } else {
    s.not_scored.push_back("field pose: no frame had sfm.scale \"metric\" with T_field_camera (no tag fit held)");
  }
  if (errors.empty()) {
    s.not_scored.push_back("trajectory error: no map could be aligned (3 or more frames with T_map_camera at distinct positions)");
    return s;
  }
  const Json stats = summaryStats(errors);
  s.metrics["frames_scored"] = errors.size();
  s.metrics["ate_rmse_m"] = std::sqrt(sq / static_cast<double>(errors.size()));
  s.metrics["ate_median_m"] = stats["median"];
  s.metrics["scale"] = largest_scale;  // the map with the most frames
  return s;
}

}  // namespace fovea::fw::score
