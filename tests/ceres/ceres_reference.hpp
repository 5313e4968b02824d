// The Ceres side of the bundle-adjustment checks: one reprojection cost and one solve, shared by the synthetic
// ring cases and the real-model case, so both compare fovea with the same reference.
#pragma once

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <array>
#include <vector>

#include "algo/sfm/ba_problem.hpp"
#include "fovea/algo/sfm/bundle_adjuster.hpp"

namespace fovea::test {

// The same residual as fovea::sfm::reprojectionResidual, with the pose as angle-axis + translation of
// T_camera_world (a different parametrisation on purpose: the minimum does not depend on it).
struct ReprojectionCost {
  double u, v, fx, fy, cx, cy;
  template <class T>
  bool operator()(const T* camera, const T* point, T* residual) const {
    T p[3];
    ceres::AngleAxisRotatePoint(camera, point, p);
    p[0] += camera[3];
    p[1] += camera[4];
    p[2] += camera[5];
    residual[0] = T(fx) * p[0] / p[2] + T(cx) - T(u);
    residual[1] = T(fy) * p[1] / p[2] + T(cy) - T(v);
    return true;
  }
};

struct CeresResult {
  double initial_cost = 0;
  double final_cost = 0;
  int iterations = 0;
  bool usable = false;
  std::vector<geo::Pose3d> poses;
};

/// Ceres (DENSE_SCHUR, one thread) on `pb`'s observations from `start`, the first `fixed` cameras held.
inline CeresResult solveWithCeres(const BaProblem& pb, const BaStart& start, int fixed, sfm::LossKind kind,
                                  double scale_px, int max_iterations, double tolerance) {
  std::vector<std::array<double, 6>> cams;
  for (const auto& T : start.T_camera_world) {
    const Eigen::Vector3d r = T.rotationVector();
    cams.push_back({r.x(), r.y(), r.z(), T.t.x(), T.t.y(), T.t.z()});
  }
  std::vector<std::array<double, 3>> pts;
  for (const auto& p : start.points) pts.push_back({p.x(), p.y(), p.z()});
  ceres::Problem problem;
  for (const auto& o : pb.observations) {
    auto* cost = new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 6, 3>(
        new ReprojectionCost{o.px.x(), o.px.y(), pb.K.fx_px, pb.K.fy_px, pb.K.cx_px, pb.K.cy_px});
    ceres::LossFunction* loss = nullptr;
    if (kind == sfm::LossKind::kHuber) loss = new ceres::HuberLoss(scale_px);
    if (kind == sfm::LossKind::kCauchy) loss = new ceres::CauchyLoss(scale_px);
    problem.AddResidualBlock(cost, loss, cams[static_cast<std::size_t>(o.camera)].data(),
                             pts[static_cast<std::size_t>(o.point)].data());
  }
  for (int c = 0; c < fixed; ++c) problem.SetParameterBlockConstant(cams[static_cast<std::size_t>(c)].data());
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.max_num_iterations = max_iterations;
  options.function_tolerance = tolerance;
  options.gradient_tolerance = tolerance;
  options.parameter_tolerance = tolerance;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  CeresResult result;
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.usable = summary.IsSolutionUsable();
  for (const auto& c : cams) {
    result.poses.push_back(
        geo::Pose3d::fromRotationVector(Eigen::Vector3d(c[0], c[1], c[2]), Eigen::Vector3d(c[3], c[4], c[5])));
  }
  return result;
}

/// fovea's options with Ceres' meaning of the same iteration limit and tolerances.
inline sfm::BaOptions<double> matchingOptions(sfm::LossKind kind, double scale_px, int max_iterations,
                                              double tolerance) {
  sfm::BaOptions<double> options;
  options.loss = {kind, scale_px};
  options.max_iterations = max_iterations;
  options.function_tolerance = tolerance;
  options.gradient_tolerance = tolerance;
  options.parameter_tolerance = tolerance;
  return options;
}

}  // namespace fovea::test
