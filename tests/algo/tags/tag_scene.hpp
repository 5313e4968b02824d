// A small tag field for pose tests: eight layout tags on two walls, a distorted 1280x720 camera, and exact
// (optionally noisy) detections of what a camera pose sees. Shared by the algo and the daemon's fusion tests.
#pragma once

#include <cmath>
#include <random>
#include <vector>

#include "algo/tags/tag_render.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/tags/tag_detection.hpp"

namespace tag_scene {

using fovea::geo::Pose3d;
using fovea::geo::Vec2;
using fovea::geo::Vec3;
namespace geo = fovea::geo;
namespace tags = fovea::tags;

inline constexpr double kSize = 0.1651;
inline constexpr double kDeg = M_PI / 180;

/// Tags 1-6 on the wall x = 0 facing +X, tags 7-8 on the side wall y = 8 facing -Y.
inline geo::FieldLayout testLayout() {
  geo::FieldLayout layout;
  layout.tag_size_m = kSize;
  int id = 1;
  for (double y : {3.0, 4.2, 5.5}) {
    for (double z : {0.6, 1.4}) layout.tags.push_back({id++, Pose3d(Eigen::Matrix3d::Identity(), Vec3<double>(0, y, z))});
  }
  for (double x : {2.0, 3.5}) {
    layout.tags.push_back({id++, Pose3d(geo::rotationFromRpy(0.0, 0.0, -M_PI / 2), Vec3<double>(x, 8.0, 1.0))});
  }
  return layout;
}

inline geo::CameraIntrinsics camera720() {
  geo::CameraIntrinsics k = geo::intrinsicsFromHfov(1280, 720, 70 * kDeg);
  k.model = geo::DistortionModel::kRadTan5;
  k.dist = {0.1, -0.2, 0.0005, -0.0003, 0.05};
  return k;
}

/// What one camera sees: detections of every layout tag fully in the frame and in front, with corner noise.
inline std::vector<tags::TagDetection> observe(const geo::CameraIntrinsics& k, const Pose3d& T_field_camera,
                                        const geo::FieldLayout& layout, double noise_px, std::mt19937& rng) {
  std::normal_distribution<double> noise(0, noise_px);
  std::vector<tags::TagDetection> out;
  const Pose3d T_camera_field = T_field_camera.inverse();
  for (const auto& tag : layout.tags) {
    const Pose3d T_camera_tag = T_camera_field * tag.T_field_tag;
    // Facing the camera: the tag's +X has a component toward the camera.
    if ((T_camera_tag.R * Vec3<double>::UnitX()).dot(T_camera_tag.t) > -0.15 * T_camera_tag.t.norm()) continue;
    tags::TagDetection d;
    d.id = tag.id;
    bool inside = true;
    for (int i = 0; i < 4; ++i) {
      const Vec3<double> p = T_camera_tag * tags::tagCorner(i, kSize);
      if (p.z() < 0.2) inside = false;
      if (!inside) break;
      const Vec2<double> px = geo::project<double>(k, p);
      inside = inside && px.x() > 5 && px.y() > 5 && px.x() < k.width_px - 6 && px.y() < k.height_px - 6;
      d.corners_px[std::size_t(i)] = px + Vec2<double>(noise(rng), noise(rng));
    }
    if (inside) out.push_back(d);
  }
  return out;
}

}  // namespace tag_scene
