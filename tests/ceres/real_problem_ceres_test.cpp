// fovea's bundle adjuster against Ceres on a real problem: a COLMAP text model written by `fovea sfm` or
// `fovea replay --sfm-out` (real feature measurements, not a synthetic ring). Hidden ([.]): it needs a model,
// named by FOVEA_CERES_MODEL=DIR, and skips with a warning without one. Both solvers start from the model's
// poses and points (a global bundle adjustment of what the local ones left), first two images fixed, Huber 1 px.
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <catch2/catch.hpp>

#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "fovea/algo/sfm/bundle_adjuster.hpp"

namespace {

using fovea::sfm::BaOptions;
using fovea::sfm::BundleAdjuster;
using fovea::sfm::LossKind;

struct RealProblem {
  fovea::sfm::Pinhole<double> K;
  std::vector<fovea::geo::Pose3d> T_camera_world;
  std::vector<Eigen::Vector3d> points;
  struct Obs {
    int camera, point;
    Eigen::Vector2d px;
  };
  std::vector<Obs> observations;
};

std::vector<std::string> dataLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  return lines;
}

// A minimal reader of the three COLMAP text files (one PINHOLE camera), enough for this check.
bool readModel(const std::string& dir, RealProblem& pb) {
  const auto cams = dataLines(dir + "/cameras.txt");
  if (cams.empty()) return false;
  {
    std::istringstream s(cams[0]);
    int id, w, h;
    std::string model;
    s >> id >> model >> w >> h >> pb.K.fx_px >> pb.K.fy_px >> pb.K.cx_px >> pb.K.cy_px;
    if (!s || model != "PINHOLE") return false;
  }
  std::map<std::int64_t, int> point_index;
  for (const auto& line : dataLines(dir + "/points3D.txt")) {
    std::istringstream s(line);
    std::int64_t id;
    double x, y, z;
    s >> id >> x >> y >> z;
    point_index[id] = static_cast<int>(pb.points.size());
    pb.points.emplace_back(x, y, z);
  }
  const auto images = dataLines(dir + "/images.txt");
  for (std::size_t i = 0; i + 1 < images.size(); i += 2) {
    std::istringstream s(images[i]);
    std::int64_t id, cam;
    double qw, qx, qy, qz, tx, ty, tz;
    s >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam;
    const int c = static_cast<int>(pb.T_camera_world.size());
    pb.T_camera_world.push_back(fovea::geo::Pose3d::fromQuaternion(qw, qx, qy, qz, Eigen::Vector3d(tx, ty, tz)));
    std::istringstream p(images[i + 1]);
    double u, v;
    std::int64_t pid;
    while (p >> u >> v >> pid) {
      if (pid < 0 || point_index.count(pid) == 0) continue;
      pb.observations.push_back({c, point_index[pid], Eigen::Vector2d(u, v)});
    }
  }
  return pb.T_camera_world.size() >= 3 && !pb.observations.empty();
}

struct Cost {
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

}  // namespace

TEST_CASE("bundle adjuster matches Ceres on a real model", "[.][ceres-real]") {
  const char* dir = std::getenv("FOVEA_CERES_MODEL");
  if (dir == nullptr) {
    WARN("SKIPPED: set FOVEA_CERES_MODEL to a COLMAP text model (fovea sfm --out or fovea replay --sfm-out)");
    return;
  }
  RealProblem pb;
  REQUIRE(readModel(dir, pb));
  const int nc = static_cast<int>(pb.T_camera_world.size());
  auto ba = BundleAdjuster<double>::create({.max_cameras = nc,
                                            .max_points = static_cast<int>(pb.points.size()),
                                            .max_observations = static_cast<int>(pb.observations.size())});
  REQUIRE(ba);
  for (int c = 0; c < nc; ++c) REQUIRE(ba->addCamera(pb.T_camera_world[static_cast<std::size_t>(c)], pb.K, c < 2));
  for (const auto& p : pb.points) REQUIRE(ba->addPoint(p));
  for (const auto& o : pb.observations) REQUIRE(ba->addObservation(o.camera, o.point, o.px));
  BaOptions<double> options;
  options.loss = {LossKind::kHuber, 1.0};
  options.max_iterations = 200;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  const auto ours = ba->solve(options);
  REQUIRE(ours);

  std::vector<std::array<double, 6>> cams;
  for (const auto& T : pb.T_camera_world) {
    const Eigen::Vector3d r = T.rotationVector();
    cams.push_back({r.x(), r.y(), r.z(), T.t.x(), T.t.y(), T.t.z()});
  }
  std::vector<std::array<double, 3>> pts;
  for (const auto& p : pb.points) pts.push_back({p.x(), p.y(), p.z()});
  ceres::Problem problem;
  for (const auto& o : pb.observations) {
    auto* cost = new ceres::AutoDiffCostFunction<Cost, 2, 6, 3>(
        new Cost{o.px.x(), o.px.y(), pb.K.fx_px, pb.K.fy_px, pb.K.cx_px, pb.K.cy_px});
    problem.AddResidualBlock(cost, new ceres::HuberLoss(1.0), cams[static_cast<std::size_t>(o.camera)].data(),
                             pts[static_cast<std::size_t>(o.point)].data());
  }
  problem.SetParameterBlockConstant(cams[0].data());
  problem.SetParameterBlockConstant(cams[1].data());
  ceres::Solver::Options co;
  co.linear_solver_type = ceres::DENSE_SCHUR;
  co.max_num_iterations = 200;
  co.function_tolerance = 1e-12;
  co.gradient_tolerance = 1e-12;
  co.parameter_tolerance = 1e-12;
  co.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(co, &problem, &summary);
  REQUIRE(summary.IsSolutionUsable());
  const double rel = std::abs(ours->final_cost - summary.final_cost) / summary.final_cost;
  WARN(dir << ": " << nc << " cameras, " << pb.points.size() << " points, " << pb.observations.size()
           << " observations; initial cost fovea " << ours->initial_cost << " ceres " << summary.initial_cost
           << "; final fovea " << ours->final_cost << " (" << ours->iterations << " iterations, "
           << fovea::sfm::baTerminationName(ours->termination) << ") ceres " << summary.final_cost << " ("
           << summary.iterations.size() << " iterations); relative difference " << rel);
  CHECK(std::abs(ours->initial_cost - summary.initial_cost) <= 1e-9 * summary.initial_cost);
  CHECK(rel < 1e-6);
}
