// Scoring SfM: absolute trajectory error of T_map_camera after a Sim(3) alignment to truth (Umeyama 1991).
#include <Eigen/Dense>
#include <cmath>

#include "score/score.hpp"

namespace fovea::fw::score {

PipelineScore scoreSfm(const ScoreInput& input) {
  PipelineScore s;
  int frames = 0, keyframes = 0;
  std::vector<Eigen::Vector3d> estimated, truth;
  for (const auto& f : input.frames) {
    const Json& r = *f.result;
    if (!r.contains("sfm") || !r["sfm"].is_object() || r["sfm"].contains("error")) continue;
    ++frames;
    const Json& sfm = r["sfm"];
    if (sfm.contains("keyframe") && sfm["keyframe"].is_boolean() && sfm["keyframe"].get<bool>()) ++keyframes;
    geo::Pose3d T;
    if (sfm.contains("T_map_camera") && readPose(sfm["T_map_camera"], T)) {
      estimated.push_back(T.t);
      truth.push_back(f.truth->T_field_camera.t);
    }
  }
  if (frames == 0) {
    s.reason = "no frame line has an sfm object (pipeline not run, not in this build, or failed on every frame)";
    return s;
  }
  s.scored = true;
  s.metrics["frames"] = frames;
  s.metrics["keyframes"] = keyframes;
  s.metrics["frames_with_pose"] = estimated.size();
  if (estimated.size() < 3) {
    s.not_scored.push_back("trajectory error: fewer than 3 frames with T_map_camera");
    return s;
  }
  // Umeyama (1991), "Least-squares estimation of transformation parameters between two point patterns": the
  // similarity truth ~ c R est + t minimising the squared error.
  const int n = static_cast<int>(estimated.size());
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (int i = 0; i < n; ++i) {
    src.col(i) = estimated[static_cast<std::size_t>(i)];
    dst.col(i) = truth[static_cast<std::size_t>(i)];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, true);
  std::vector<double> errors;
  double sq = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = T.topLeftCorner<3, 3>() * src.col(i) + T.topRightCorner<3, 1>();
    const double e = (p - dst.col(i)).norm();
    errors.push_back(e);
    sq += e * e;
  }
  const Json stats = summaryStats(errors);
  s.metrics["ate_rmse_m"] = std::sqrt(sq / n);
  s.metrics["ate_median_m"] = stats["median"];
  s.metrics["scale"] = std::cbrt(T.topLeftCorner<3, 3>().determinant());
  return s;
}

}  // namespace fovea::fw::score
