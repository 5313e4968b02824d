// Aiming: yaw error and distance from the robot to a configured field target, from the field pose or one tag.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>

#include "fovea/algo/geometry/field_layout.hpp"
#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::tags {

/// A point on the field to aim at, with the tags mounted on the same element (for the tag-relative solution).
struct AimTarget {
  const char* name = "";
  geo::Vec3<double> p_field = geo::Vec3<double>::Zero();  ///< metres, WPILib field frame
  std::array<int, 4> tag_ids{-1, -1, -1, -1};             ///< -1 = unused slot
};

/// The 2024 speaker openings (game manual: the opening's centre is about 2.045 m high, about 0.27 m in front of
/// the speaker's centre tags 7 and 4; tags 8 and 3 sit on the same face). Approximate to a few centimetres;
/// boards can configure their own targets.
inline AimTarget speaker2024(bool red) {
  AimTarget t;
  t.name = red ? "speaker_red" : "speaker_blue";
  t.p_field = red ? geo::Vec3<double>(16.579 - 0.267, 5.548, 2.045) : geo::Vec3<double>(-0.038 + 0.267, 5.548, 2.045);
  t.tag_ids = red ? std::array<int, 4>{4, 3, -1, -1} : std::array<int, 4>{7, 8, -1, -1};
  return t;
}

/// How an aiming solution was found.
enum class AimSource : std::uint8_t { kNone, kFieldPose, kTagRelative };

/// Where the target is from the robot.
struct AimSolution {
  AimSource source = AimSource::kNone;
  double yaw_error_rad = 0;  ///< turn the robot by this (counter-clockwise positive) to face the target
  double distance_m = 0;     ///< horizontal distance from the robot's centre
  double height_m = 0;       ///< target height above the robot's origin
  int tag_id = -1;           ///< the tag used for a tag-relative solution
};

/// The target in the robot frame: yaw = atan2(y, x), horizontal distance.
inline AimSolution aimAt(const geo::Vec3<double>& p_robot, AimSource source) {
  AimSolution a;
  a.source = source;
  a.yaw_error_rad = std::atan2(p_robot.y(), p_robot.x());
  a.distance_m = std::hypot(p_robot.x(), p_robot.y());
  a.height_m = p_robot.z();
  return a;
}

/// Aiming from the robot's field pose.
inline AimSolution aimFromFieldPose(const geo::Pose3d& T_field_robot, const AimTarget& target) {
  return aimAt(T_field_robot.inverse() * target.p_field, AimSource::kFieldPose);
}

/// Aiming from one tag of the target alone (no field pose needed, immune to layout errors elsewhere on the
/// field): the target is expressed in the tag's frame from the layout, then brought to the robot through the
/// tag's pose in the camera: p_robot = T_robot_camera * T_camera_tag * T_tag_field * p_field.
inline AimSolution aimFromTag(const geo::Pose3d& T_robot_camera, const geo::Pose3d& T_camera_tag,
                              const geo::FieldTag& tag, const AimTarget& target) {
  const geo::Vec3<double> p_tag = tag.T_field_tag.inverse() * target.p_field;
  AimSolution a = aimAt(T_robot_camera * (T_camera_tag * p_tag), AimSource::kTagRelative);
  a.tag_id = tag.id;
  return a;
}

/// True when `id` is one of the target's tags.
inline bool targetHasTag(const AimTarget& target, int id) {
  for (int t : target.tag_ids) {
    if (t >= 0 && t == id) return true;
  }
  return false;
}

}  // namespace fovea::tags
