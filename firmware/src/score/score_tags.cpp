// Scoring the tag pipeline: recall, false positives, corner error, single-tag translation, field pose.
#include <algorithm>
#include <cmath>
#include <numbers>

#include "score/score.hpp"

namespace fovea::fw::score {

PipelineScore scoreTags(const ScoreInput& input) {
  PipelineScore s;
  int frames_with_tags = 0;
  std::int64_t expected = 0, detected = 0, false_positives = 0, detections = 0;
  std::vector<double> corner_px, translation_m, translation_pct;
  std::vector<double> field_t_m, field_r_deg;
  // Multi-tag solves whose tags are all within 5 m, frontal detections (view within 15 deg of the tag's normal)
  // and their ambiguity, recall within 5 m.
  std::vector<double> near_t_m, near_r_deg;
  std::int64_t frontal = 0, frontal_flagged = 0, expected_near = 0, detected_near = 0;
  int frames_with_field_pose = 0, frames_expecting_pose = 0;
  bool any_pose = false;
  for (const auto& f : input.frames) {
    const Json& r = *f.result;
    if (!r.contains("tags") || !r["tags"].is_object() || r["tags"].contains("error")) continue;
    ++frames_with_tags;
    const Json& tags = r["tags"];
    const Json empty = Json::array();
    const Json& dets = tags.contains("detections") && tags["detections"].is_array() ? tags["detections"] : empty;
    std::vector<bool> used(f.truth->tags.size(), false);
    int expected_here = 0;
    for (const auto& t : f.truth->tags) {
      const bool exp = t.in_image && t.occluded_fraction == 0;
      expected_here += exp ? 1 : 0;
      expected_near += exp && t.distance_m <= 5.0 ? 1 : 0;
    }
    double used_max_distance_m = 0;
    expected += expected_here;
    for (const auto& d : dets) {
      ++detections;
      if (!d.contains("id") || !d["id"].is_number_integer()) continue;
      const int id = d["id"].get<int>();
      std::size_t match = f.truth->tags.size();
      for (std::size_t i = 0; i < f.truth->tags.size(); ++i) {
        if (f.truth->tags[i].id == id && !used[i]) match = i;
      }
      if (match == f.truth->tags.size()) {
        ++false_positives;
        continue;
      }
      used[match] = true;
      const hal::TruthTag& truth = f.truth->tags[match];
      if (truth.in_image && truth.occluded_fraction == 0) {
        ++detected;
        if (truth.distance_m <= 5.0) ++detected_near;
      }
      if (d.contains("used") && d["used"].is_boolean() && d["used"].get<bool>()) {
        used_max_distance_m = std::max(used_max_distance_m, truth.distance_m);
      }
      const double view_rad = std::acos(std::clamp(truth.T_camera_tag.R.col(0).dot(-truth.T_camera_tag.t.normalized()), -1.0, 1.0));
      if (view_rad < 15 * std::numbers::pi / 180 && d.contains("ambiguity") && d["ambiguity"].is_number()) {
        ++frontal;
        if (d["ambiguity"].get<double>() > 0.2) ++frontal_flagged;
      }
      if (d.contains("corners_px") && d["corners_px"].is_array() && d["corners_px"].size() == 4) {
        for (std::size_t c = 0; c < 4; ++c) {
          const Json& p = d["corners_px"][c];
          if (!p.is_array() || p.size() != 2) continue;
          corner_px.push_back(std::hypot(p[0].get<double>() - truth.corners_px[c].x(), p[1].get<double>() - truth.corners_px[c].y()));
        }
      }
      geo::Pose3d T;
      if (d.contains("T_camera_tag") && readPose(d["T_camera_tag"], T)) {
        any_pose = true;
        const double e = (T.t - truth.T_camera_tag.t).norm();
        translation_m.push_back(e);
        translation_pct.push_back(100 * e / std::max(1e-9, truth.distance_m));
      }
    }
    if (expected_here > 0) ++frames_expecting_pose;
    if (tags.contains("field_pose") && tags["field_pose"].is_object()) {
      geo::Pose3d T;
      if (tags["field_pose"].contains("T_field_robot") && readPose(tags["field_pose"]["T_field_robot"], T)) {
        ++frames_with_field_pose;
        field_t_m.push_back((T.t - f.truth->T_field_robot.t).norm());
        field_r_deg.push_back(geo::rotationDistanceRad(T, f.truth->T_field_robot) * 180 / std::numbers::pi);
        const Json& fp = tags["field_pose"];
        if (fp.contains("tag_count") && fp["tag_count"].is_number_integer() && fp["tag_count"].get<int>() >= 2 &&
            used_max_distance_m > 0 && used_max_distance_m <= 5.0) {
          near_t_m.push_back(field_t_m.back());
          near_r_deg.push_back(field_r_deg.back());
        }
      }
    }
  }
  if (frames_with_tags == 0) {
    s.reason = "no frame line has a tags object (pipeline not run, not in this build, or failed on every frame)";
    return s;
  }
  s.scored = true;
  s.metrics["frames"] = frames_with_tags;
  s.metrics["expected"] = expected;
  s.metrics["detected"] = detected;
  s.metrics["recall"] = expected > 0 ? Json(static_cast<double>(detected) / static_cast<double>(expected)) : Json(nullptr);
  s.metrics["detections"] = detections;
  s.metrics["false_positives"] = false_positives;
  s.metrics["corner_error_px"] = summaryStats(corner_px);
  if (corner_px.empty()) s.not_scored.push_back("corner error: no detection carried corners_px for a truth tag");
  if (any_pose) {
    Json t = summaryStats(translation_m);
    Json pct = summaryStats(translation_pct);
    s.metrics["single_tag_translation_error"] = {{"median_m", t["median"]}, {"median_pct_of_distance", pct["median"]},
                                                 {"p95_pct", pct["p95"]}, {"n", t["n"]}};
  } else {
    s.not_scored.push_back("single-tag pose: no detection carried T_camera_tag");
  }
  if (frames_with_field_pose > 0) {
    Json t = summaryStats(field_t_m);
    Json r = summaryStats(field_r_deg);
    s.metrics["field_pose"] = {{"frames", frames_with_field_pose},
                               {"frames_expecting", frames_expecting_pose},
                               {"median_translation_m", t["median"]},
                               {"p95_translation_m", t["p95"]},
                               {"median_rotation_deg", r["median"]}};
  } else {
    s.not_scored.push_back("field pose: no frame had tags.field_pose with T_field_robot");
  }
  s.metrics["recall_within_5m"] =
      expected_near > 0 ? Json(static_cast<double>(detected_near) / static_cast<double>(expected_near)) : Json(nullptr);
  if (!near_t_m.empty()) {
    Json t = summaryStats(near_t_m);
    Json r = summaryStats(near_r_deg);
    s.metrics["multi_tag_within_5m"] = {{"frames", near_t_m.size()},
                                        {"median_translation_m", t["median"]},
                                        {"p95_translation_m", t["p95"]},
                                        {"median_rotation_deg", r["median"]},
                                        {"p95_rotation_deg", r["p95"]}};
  } else {
    s.not_scored.push_back("multi-tag within 5 m: no frame with a solve over >= 2 tags all within 5 m");
  }
  s.metrics["frontal_ambiguity"] = {{"detections", frontal},
                                    {"flagged", frontal_flagged},
                                    {"flagged_fraction", frontal > 0 ? Json(static_cast<double>(frontal_flagged) / static_cast<double>(frontal)) : Json(nullptr)}};
  return s;
}

}  // namespace fovea::fw::score
