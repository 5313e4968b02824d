// fovea's bundle adjuster against Ceres on the same problems: the same final cost within 1e-6 relative (random
// rings with noise, outliers, Huber and Cauchy losses, fixed cameras). Host only: Ceres is a test dependency.
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <catch2/catch.hpp>

#include "algo/sfm/ba_problem.hpp"
#include "fovea/algo/sfm/bundle_adjuster.hpp"

using fovea::sfm::BaOptions;
using fovea::sfm::BundleAdjuster;
using fovea::sfm::LossKind;

namespace {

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
  bool usable = false;
  std::vector<fovea::geo::Pose3d> poses;
};

CeresResult solveWithCeres(const fovea::test::BaProblem& pb, const fovea::test::BaStart& start, int fixed,
                           LossKind kind, double scale_px) {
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
    if (kind == LossKind::kHuber) loss = new ceres::HuberLoss(scale_px);
    if (kind == LossKind::kCauchy) loss = new ceres::CauchyLoss(scale_px);
    problem.AddResidualBlock(cost, loss, cams[static_cast<std::size_t>(o.camera)].data(),
                             pts[static_cast<std::size_t>(o.point)].data());
  }
  for (int c = 0; c < fixed; ++c) problem.SetParameterBlockConstant(cams[static_cast<std::size_t>(c)].data());
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.max_num_iterations = 500;
  options.function_tolerance = 1e-15;
  options.gradient_tolerance = 1e-15;
  options.parameter_tolerance = 1e-15;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  CeresResult result;
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.usable = summary.IsSolutionUsable();
  for (const auto& c : cams) {
    result.poses.push_back(fovea::geo::Pose3d::fromRotationVector(Eigen::Vector3d(c[0], c[1], c[2]),
                                                                  Eigen::Vector3d(c[3], c[4], c[5])));
  }
  return result;
}

BaOptions<double> tightOptions(LossKind kind, double scale_px) {
  BaOptions<double> options;
  options.loss = {kind, scale_px};
  options.max_iterations = 500;
  options.function_tolerance = 1e-15;
  options.gradient_tolerance = 1e-15;
  options.parameter_tolerance = 1e-15;
  return options;
}

struct Case {
  const char* name;
  int cameras, points;
  double noise_px, outliers;
  int fixed;
  LossKind loss;
  double scale_px;
  std::uint32_t seed;
};

// Solves one case with both and requires the same final cost (1e-6 relative) and, when the gauge is fixed,
// the same poses.
void compareWithCeres(const Case& c) {
  INFO(c.name);
  auto ba = BundleAdjuster<double>::create({.max_cameras = 24, .max_points = 400, .max_observations = 8000});
  REQUIRE(ba.has_value());
  const auto pb = fovea::test::makeRingProblem(c.cameras, c.points, c.noise_px, c.outliers, c.seed,
                                               c.cameras >= 16 ? 3.0 : 1.6);
  const auto start = fovea::test::perturb(pb, c.fixed, 0.01, 0.03, 0.03, c.seed + 1000);
  REQUIRE(fovea::test::load(*ba, pb, start, c.fixed));
  const auto ours = ba->solve(tightOptions(c.loss, c.scale_px));
  REQUIRE(ours.has_value());
  const CeresResult ref = solveWithCeres(pb, start, c.fixed, c.loss, c.scale_px);
  REQUIRE(ref.usable);
  const double rel = std::abs(ours->final_cost - ref.final_cost) / ref.final_cost;
  WARN(c.name << ": " << pb.observations.size() << " observations, fovea " << ours->final_cost << " ("
              << ours->iterations << " iterations, " << fovea::sfm::baTerminationName(ours->termination)
              << ") ceres " << ref.final_cost << ", relative difference " << rel);
  // Same loss definitions, so the initial costs agree to rounding.
  REQUIRE(std::abs(ours->initial_cost - ref.initial_cost) <= 1e-9 * ref.initial_cost);
  REQUIRE(rel < 1e-6);
  if (c.fixed >= 2) {
    // With two cameras fixed the gauge is fixed too, so the poses themselves agree.
    for (int k = 0; k < c.cameras; ++k) {
      REQUIRE(fovea::geo::rotationDistanceRad(ba->pose(k), ref.poses[static_cast<std::size_t>(k)]) < 1e-6);
      REQUIRE((ba->pose(k).t - ref.poses[static_cast<std::size_t>(k)].t).norm() < 1e-6);
    }
  }
}

}  // namespace

TEST_CASE("bundle adjuster matches Ceres on least-squares rings", "[ceres][sfm]") {
  compareWithCeres({"least squares, 2 fixed", 8, 150, 0.5, 0.0, 2, LossKind::kTrivial, 1.0, 101});
  compareWithCeres({"least squares, 1 fixed", 12, 200, 1.0, 0.0, 1, LossKind::kTrivial, 1.0, 102});
}

TEST_CASE("bundle adjuster matches Ceres with the Huber loss", "[ceres][sfm]") {
  compareWithCeres({"huber with outliers", 10, 200, 0.5, 0.08, 2, LossKind::kHuber, 2.0, 103});
  compareWithCeres({"huber, 20 cameras", 20, 200, 0.6, 0.05, 2, LossKind::kHuber, 1.0, 106});
}

TEST_CASE("bundle adjuster matches Ceres with the Cauchy loss", "[ceres][sfm]") {
  compareWithCeres({"cauchy with outliers", 10, 200, 0.5, 0.08, 2, LossKind::kCauchy, 2.0, 104});
  compareWithCeres({"cauchy, wide ring, half fixed", 16, 200, 0.8, 0.03, 8, LossKind::kCauchy, 1.5, 105});
}
