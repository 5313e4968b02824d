// Scoring the note pipeline: recall within the expected range, precision, false-positive frames, floor error.
#include <cmath>

#include "score/score.hpp"

namespace fovea::fw::score {

PipelineScore scoreNotes(const ScoreInput& input) {
  PipelineScore s;
  int frames = 0, frames_with_fp = 0;
  std::int64_t expected = 0, matched = 0, detections = 0, false_positives = 0;
  std::vector<double> error_m, error_pct;
  std::vector<double> ray_pct, seed_pct;  // per placement method, of the matched notes that carry it
  for (const auto& f : input.frames) {
    const Json& r = *f.result;
    if (!r.contains("notes") || !r["notes"].is_object() || r["notes"].contains("error")) continue;
    ++frames;
    const Json empty = Json::array();
    const Json& notes = r["notes"].contains("notes") && r["notes"]["notes"].is_array() ? r["notes"]["notes"] : empty;
    const auto& truth = f.truth->notes;
    std::vector<bool> used(truth.size(), false);
    for (const auto& t : truth) {
      if (t.in_image && t.occluded_fraction == 0 && t.distance_m <= input.options.notes_max_distance_m) ++expected;
    }
    int fp_here = 0;
    for (const auto& n : notes) {
      ++detections;
      if (!n.contains("x_m") || !n.contains("y_m") || !n["x_m"].is_number() || !n["y_m"].is_number()) {
        ++fp_here;
        continue;
      }
      const double x = n["x_m"].get<double>(), y = n["y_m"].get<double>();
      // Nearest unused truth note within the gate max(0.25 m, 15 % of its distance).
      std::size_t best = truth.size();
      double best_d = 1e30;
      for (std::size_t i = 0; i < truth.size(); ++i) {
        if (used[i]) continue;
        const double d = std::hypot(x - truth[i].x_m, y - truth[i].y_m);
        if (d <= std::max(0.25, 0.15 * truth[i].distance_m) && d < best_d) {
          best = i;
          best_d = d;
        }
      }
      if (best == truth.size()) {
        ++fp_here;
        continue;
      }
      used[best] = true;
      const auto& t = truth[best];
      if (t.in_image && t.occluded_fraction == 0 && t.distance_m <= input.options.notes_max_distance_m) ++matched;
      error_m.push_back(best_d);
      error_pct.push_back(100 * best_d / std::max(1e-9, t.distance_m));
      const auto method_pct = [&](const char* key, std::vector<double>& into) {
        if (!n.contains(key) || !n[key].is_object() || !n[key].contains("x_m") || !n[key]["x_m"].is_number()) return;
        const double e = std::hypot(n[key]["x_m"].get<double>() - t.x_m, n[key]["y_m"].get<double>() - t.y_m);
        into.push_back(100 * e / std::max(1e-9, t.distance_m));
      };
      method_pct("ray", ray_pct);
      method_pct("seed", seed_pct);
    }
    false_positives += fp_here;
    if (fp_here > 0) ++frames_with_fp;
  }
  if (frames == 0) {
    s.reason = "no frame line has a notes object (pipeline not run, not in this build, or failed on every frame)";
    return s;
  }
  s.scored = true;
  s.metrics["frames"] = frames;
  s.metrics["max_distance_m"] = input.options.notes_max_distance_m;
  s.metrics["expected"] = expected;
  s.metrics["matched"] = matched;
  s.metrics["recall"] = expected > 0 ? Json(static_cast<double>(matched) / static_cast<double>(expected)) : Json(nullptr);
  s.metrics["detections"] = detections;
  s.metrics["false_positives"] = false_positives;
  s.metrics["precision"] =
      detections > 0 ? Json(static_cast<double>(detections - false_positives) / static_cast<double>(detections)) : Json(nullptr);
  s.metrics["frames_with_false_positive"] = frames_with_fp;
  s.metrics["false_positive_frame_rate"] = static_cast<double>(frames_with_fp) / frames;
  const Json e = summaryStats(error_m);
  const Json pct = summaryStats(error_pct);
  s.metrics["position_error"] = {{"median_m", e["median"]}, {"mean_m", e["mean"]}, {"p95_m", e["p95"]},
                                 {"median_pct_of_distance", pct["median"]}, {"n", e["n"]}};
  // The note pipeline reports both placements: (b) "ray", the calibrated ray to the Note's plane, and (a)
  // "seed", the seed team's field-of-view method; each scored on the notes matched above.
  const Json ray = summaryStats(ray_pct);
  const Json seed = summaryStats(seed_pct);
  s.metrics["position_error_by_method"] = {
      {"ray", {{"median_pct_of_distance", ray["median"]}, {"p95_pct_of_distance", ray["p95"]}, {"n", ray["n"]}}},
      {"seed", {{"median_pct_of_distance", seed["median"]}, {"p95_pct_of_distance", seed["p95"]}, {"n", seed["n"]}}}};
  if (expected == 0) s.not_scored.push_back("recall: no truth note was fully in view within max_distance_m");
  if (ray_pct.empty() && seed_pct.empty() && !error_m.empty()) {
    s.not_scored.push_back("per-method floor error: no matched note carries ray or seed placements");
  }
  return s;
}

}  // namespace fovea::fw::score
