// Synthetic bundle-adjustment problems for tests: a ring of cameras around a point cloud, exact truth, pixel
// noise, outliers, and perturbed starting estimates. Shared by the algo tests and the Ceres comparison.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/sfm/bundle_adjuster.hpp"
#include "fovea/algo/sfm/lie.hpp"

namespace fovea::test {

struct BaObservation {
  int camera = 0;
  int point = 0;
  Eigen::Vector2d px;
};

/// A problem with its truth: `T_camera_world` and `points` are exact, `observations` carry noise and outliers.
struct BaProblem {
  sfm::Pinhole<double> K{500.0, 500.0, 320.0, 240.0};
  int width_px = 640, height_px = 480;
  std::vector<geo::Pose3d> T_camera_world;
  std::vector<Eigen::Vector3d> points;
  std::vector<BaObservation> observations;
};

/// The pose of a camera at `centre` looking at `target` with world +z up (OpenCV axes: x right, y down).
inline geo::Pose3d lookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R_world_camera;
  R_world_camera.col(0) = x;
  R_world_camera.col(1) = y;
  R_world_camera.col(2) = z;
  const Eigen::Matrix3d R = R_world_camera.transpose();
  return geo::Pose3d(R, -(R * centre));
}

/// `cameras` on a ring of radius 4 m (0.3 m height wobble) over `arc_rad` looking at a 2 m cube of `points`
/// random points; every point inside an image is observed there, with Gaussian noise of `noise_px` and, with
/// probability `outlier_fraction`, replaced by a uniform random pixel. Draws are sequenced (no two draws in
/// one expression: GCC targets order arguments differently).
inline BaProblem makeRingProblem(int cameras, int points, double noise_px, double outlier_fraction,
                                 std::uint32_t seed, double arc_rad = 1.6) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> cube(-1.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 1.0);
  BaProblem pb;
  for (int c = 0; c < cameras; ++c) {
    const double a = arc_rad * c / std::max(1, cameras - 1);
    const double h = 0.3 * std::sin(3.0 * a);
    pb.T_camera_world.push_back(lookAt(Eigen::Vector3d(4.0 * std::cos(a), 4.0 * std::sin(a), h),
                                       Eigen::Vector3d::Zero()));
  }
  for (int p = 0; p < points; ++p) {
    const double x = cube(rng);
    const double y = cube(rng);
    const double z = cube(rng);
    pb.points.emplace_back(x, y, z);
  }
  for (int p = 0; p < points; ++p) {
    for (int c = 0; c < cameras; ++c) {
      const Eigen::Vector3d pc = pb.T_camera_world[c] * pb.points[p];
      const Eigen::Vector2d px(pb.K.fx_px * pc.x() / pc.z() + pb.K.cx_px, pb.K.fy_px * pc.y() / pc.z() + pb.K.cy_px);
      if (pc.z() <= 0.1 || px.x() < 0 || px.y() < 0 || px.x() >= pb.width_px || px.y() >= pb.height_px) continue;
      Eigen::Vector2d obs = px;
      const double nx = noise(rng);
      const double ny = noise(rng);
      obs += noise_px * Eigen::Vector2d(nx, ny);
      if (unit(rng) < outlier_fraction) {
        const double ox = unit(rng);
        const double oy = unit(rng);
        obs = Eigen::Vector2d(ox * pb.width_px, oy * pb.height_px);
      }
      pb.observations.push_back({c, p, obs});
    }
  }
  return pb;
}

/// Starting estimates: each pose moved by a random left increment (rotation sigma `rot_rad`, translation sigma
/// `trans_m`) except the first `fixed_cameras`, each point by Gaussian noise of `point_m`.
struct BaStart {
  std::vector<geo::Pose3d> T_camera_world;
  std::vector<Eigen::Vector3d> points;
};

inline BaStart perturb(const BaProblem& pb, int fixed_cameras, double rot_rad, double trans_m, double point_m,
                       std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  BaStart s;
  for (std::size_t c = 0; c < pb.T_camera_world.size(); ++c) {
    sfm::Vec6<double> xi;
    for (int k = 0; k < 6; ++k) xi(k) = n(rng) * (k < 3 ? trans_m : rot_rad);
    geo::Pose3d T = pb.T_camera_world[c];
    if (static_cast<int>(c) >= fixed_cameras) sfm::applyLeftIncrement<double>(T, xi);
    s.T_camera_world.push_back(T);
  }
  for (const Eigen::Vector3d& p : pb.points) {
    const double dx = n(rng);
    const double dy = n(rng);
    const double dz = n(rng);
    s.points.push_back(p + point_m * Eigen::Vector3d(dx, dy, dz));
  }
  return s;
}

/// Loads a problem into an adjuster of scalar S (the first `fixed_cameras` cameras fixed). Returns false when
/// a capacity is too small.
template <class S>
bool load(sfm::BundleAdjuster<S>& ba, const BaProblem& pb, const BaStart& start, int fixed_cameras) {
  ba.clear();
  for (std::size_t c = 0; c < start.T_camera_world.size(); ++c) {
    if (!ba.addCamera(start.T_camera_world[c].template cast<S>(), pb.K.template cast<S>(),
                      static_cast<int>(c) < fixed_cameras)) {
      return false;
    }
  }
  for (const Eigen::Vector3d& p : start.points) {
    if (!ba.addPoint(p.cast<S>())) return false;
  }
  for (const BaObservation& o : pb.observations) {
    if (!ba.addObservation(o.camera, o.point, o.px.cast<S>())) return false;
  }
  return true;
}

}  // namespace fovea::test
