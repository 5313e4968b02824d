// Placing a Note seen at a pixel on the floor: the seed's field-of-view method (a) and fovea's calibrated ray method (b).
#pragma once

#include <cmath>

#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::note {

/// A Note's position in the robot frame (WPILib: x forward, y left, metres, origin on the floor under the robot's
/// centre) with its horizontal distance and bearing from that origin (bearing positive to the left).
struct FloorPosition {
  bool valid = false;
  double x_m = 0, y_m = 0;
  double distance_m = 0;
  double bearing_rad = 0;
  double range_m = 0;  ///< camera-to-note distance along the ray (for the size check), 0 when unknown
};

inline FloorPosition fromRobotXy(double x_m, double y_m, double range_m) {
  return {true, x_m, y_m, std::hypot(x_m, y_m), std::atan2(y_m, x_m), range_m};
}

/// Method (b): undistort `pixel` with the calibration, cast the ray through T_robot_camera (OpenCV camera frame)
/// and intersect it with the horizontal plane z = plane_height_m (the Note's centre height, 1 in = 0.0254 m,
/// where its silhouette's centre lies). Invalid when undistortion fails or the ray does not go down to the plane
/// (at or above the horizon, or the camera below the plane).
inline FloorPosition placeByRay(const geo::CameraIntrinsics& k, const geo::Pose3d& T_robot_camera, double px,
                                double py, double plane_height_m) {
  const auto ray = geo::unprojectRay<double>(k, geo::Vec2<double>(px, py));
  if (!ray) return {};
  const geo::Vec3<double> dir = T_robot_camera.R * *ray;
  const double dz = plane_height_m - T_robot_camera.t.z();
  if (!(dir.z() < -1e-9) || !(dz < 0)) return {};
  const double s = dz / dir.z();
  const geo::Vec3<double> p = T_robot_camera.t + s * dir;
  return fromRobotXy(p.x(), p.y(), s);
}

/// Parameters of the seed's method (a): a linear pixel-to-angle map through the field of view, the camera's height
/// above the floor and its upward pitch, the camera's position and yaw on the robot.
struct SeedGeometry {
  int width_px = 0, height_px = 0;
  double hfov_rad = 0, vfov_rad = 0;
  double camera_height_m = 0;   ///< above the floor (the seed's 12.75 in)
  double pitch_up_rad = 0;      ///< optical axis above horizontal
  double x_m = 0, y_m = 0, yaw_rad = 0;  ///< camera position and heading on the robot
};

/// Method (a), the seed team's: angles proportional to the pixel offset from the image centre
/// (angle = offset / (size / 2) * fov / 2), ground distance d = h / tan(theta) with theta the angle below the
/// horizon, then polar to x, y. Ignores distortion and the Note's own height (that is what (b) fixes).
inline FloorPosition placeBySeed(const SeedGeometry& g, double px, double py) {
  if (g.width_px <= 0 || g.height_px <= 0) return {};
  const double half_w = 0.5 * g.width_px, half_h = 0.5 * g.height_px;
  const double yaw_right = (px - half_w) / half_w * 0.5 * g.hfov_rad;
  const double down = (py - half_h) / half_h * 0.5 * g.vfov_rad - g.pitch_up_rad;
  if (!(down > 1e-6)) return {};
  const double d = g.camera_height_m / std::tan(down);
  const double heading = g.yaw_rad - yaw_right;
  return fromRobotXy(g.x_m + d * std::cos(heading), g.y_m + d * std::sin(heading), 0);
}

/// Seed geometry from a calibration and a mounting: fields of view from the focal lengths
/// (2 atan(size / (2 f))), height and position from T_robot_camera, pitch and yaw from its optical axis.
inline SeedGeometry seedGeometryFrom(const geo::CameraIntrinsics& k, const geo::Pose3d& T_robot_camera) {
  SeedGeometry g;
  g.width_px = k.width_px;
  g.height_px = k.height_px;
  g.hfov_rad = k.fx > 0 ? 2 * std::atan(0.5 * k.width_px / k.fx) : 0;
  g.vfov_rad = k.fy > 0 ? 2 * std::atan(0.5 * k.height_px / k.fy) : 0;
  g.camera_height_m = T_robot_camera.t.z();
  const geo::Vec3<double> axis = T_robot_camera.R.col(2);  // OpenCV z, the optical axis, in the robot frame
  g.pitch_up_rad = std::atan2(axis.z(), std::hypot(axis.x(), axis.y()));
  g.yaw_rad = std::atan2(axis.y(), axis.x());
  g.x_m = T_robot_camera.t.x();
  g.y_m = T_robot_camera.t.y();
  return g;
}

}  // namespace fovea::note
