// Ground truth of a simulated recording (truth.json, docs/RECORDING.md): per-frame poses, tag corners, notes.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/geometry/camera_model.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/hal/json.hpp"

namespace fovea::hal {

/// One layout tag as the camera saw it.
struct TruthTag {
  int id = 0;
  std::array<geo::Vec2<double>, 4> corners_px{};  ///< libapriltag order, OpenCV pixel convention, distorted
  geo::Vec2<double> center_px = geo::Vec2<double>::Zero();
  geo::Pose3d T_camera_tag;  ///< tag in WPILib's tag frame
  double distance_m = 0;
  bool in_image = false;           ///< all four corners inside [0, w-1] x [0, h-1]
  double occluded_fraction = 0;    ///< of 5 sample points, those hidden by nearer geometry
};

/// An ellipse in the image: centre, full axis lengths, major-axis direction from +x toward +y.
struct TruthEllipse {
  geo::Vec2<double> center_px = geo::Vec2<double>::Zero();
  double major_px = 0;
  double minor_px = 0;
  double angle_rad = 0;
};

/// One note as the camera saw it.
struct TruthNote {
  int id = 0;
  geo::Vec3<double> field_m = geo::Vec3<double>::Zero();  ///< torus centre in the field frame
  double x_m = 0, y_m = 0;            ///< centre in the robot frame (X forward, Y left)
  double distance_m = 0, bearing_rad = 0;
  geo::Vec2<double> center_px = geo::Vec2<double>::Zero();
  TruthEllipse ellipse_outer;         ///< outer circle (silhouette from above)
  TruthEllipse ellipse_center;        ///< centre ring
  bool in_image = false;
  double occluded_fraction = 0;
};

/// Truth of one frame.
struct FrameTruth {
  std::int64_t frame = 0;
  std::string file;
  std::int64_t capture_us = 0;  ///< start of exposure
  std::int64_t time_us = 0;     ///< middle of exposure: the instant the poses describe
  std::int32_t exposure_us = 0;
  float gain = 0;
  geo::Pose3d T_field_robot;
  geo::Pose3d T_field_camera;
  std::vector<TruthTag> tags;    ///< sorted by id
  std::vector<TruthNote> notes;  ///< sorted by id
};

/// A note of the scene, in the field frame.
struct FieldNote {
  int id = 0;
  double x_m = 0, y_m = 0;
};

/// truth.json.
struct Truth {
  std::string generator;
  std::string scene;
  std::string path;
  std::uint64_t seed = 0;
  std::string camera;
  std::string layout_name;
  std::string family;
  double tag_size_m = 0;
  geo::Pose3d T_robot_camera;
  double note_outer_diameter_m = 0.3556;
  double note_thickness_m = 0.0508;
  std::vector<FieldNote> notes_field;
  std::vector<FrameTruth> frames;  ///< in frame order

  /// The frame with `frame` index, or nullptr (binary search: frames are sorted).
  [[nodiscard]] const FrameTruth* find(std::int64_t frame) const;
};

[[nodiscard]] json::Json truthToJson(const Truth& truth);
[[nodiscard]] Expected<Truth> parseTruth(const json::Json& document, std::string_view origin);
[[nodiscard]] Expected<Truth> readTruth(const std::string& path);
[[nodiscard]] Status writeTruth(const std::string& path, const Truth& truth);
/// Writes trajectory.tum: "timestamp tx ty tz qx qy qz qw" of T_field_camera per frame (timestamp in s).
[[nodiscard]] Status writeTrajectoryTum(const std::string& path, const Truth& truth);

}  // namespace fovea::hal
