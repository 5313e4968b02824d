// What the NT4 publisher takes from a camera's pipelines each frame: plain, fixed-size data (no pipeline types),
// so the daemon maps its results into it and the publisher depends on nothing else.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace fovea::fw::nt4 {

/// A rigid transform: translation in metres, rotation as a unit quaternion (w, x, y, z).
struct Transform3 {
  double x_m = 0, y_m = 0, z_m = 0;
  double qw = 1, qx = 0, qy = 0, qz = 0;
};

/// One AprilTag seen by the camera.
struct TagObservation {
  int id = 0;
  double tx_deg = 0;        ///< horizontal angle of the tag centre from the principal point, positive right
  double ty_deg = 0;        ///< vertical angle from the principal point, positive up
  double area_percent = 0;  ///< tag area as a percentage of the image area (0..100)
  double skew_deg = 0;
  double ambiguity = 0;     ///< pose ambiguity: reprojection error of the best over the alternate solution
  double distance_camera_m = 0;  ///< camera centre to tag centre
  double distance_robot_m = 0;   ///< robot origin to tag centre
  /// Camera (WPILib axes: X forward, Y left, Z up) to tag (WPILib tag frame, +X out of the face), both
  /// solutions of the single-tag PnP, best first.
  Transform3 T_camera_tag_best;
  Transform3 T_camera_tag_alt;
  std::array<std::array<double, 2>, 4> corners_px{};  ///< detected corners, image pixels (x right, y down)
  bool used_in_pose = false;  ///< part of the multi-tag field pose
};

/// One game piece (note) on the floor.
struct NoteObservation {
  double x_m = 0, y_m = 0;  ///< robot frame (X forward, Y left)
  double distance_m = 0;    ///< robot origin to note centre, on the floor
  double bearing_rad = 0;   ///< atan2(y, x): positive to the left
  double score = 0;         ///< ranking score (size over distance); the first note is the best
};

/// One frame's results of one camera.
struct CameraSnapshot {
  static constexpr std::size_t kMaxTags = 16;  // two per field face, eight faces in view at most
  static constexpr std::size_t kMaxNotes = 8;  // more notes than this are never in one view in practice

  std::uint64_t sequence = 0;            ///< frame sequence number
  std::int64_t capture_us = 0;           ///< capture time, local CLOCK_MONOTONIC (the V4L2 buffer stamp)
  std::int64_t capture_latency_us = 0;   ///< sensor exposure to buffer stamp, when the camera reports it (else 0)
  std::int64_t processing_latency_us = 0;  ///< buffer stamp to result ready
  double fps = 0;                        ///< processed frames per second, recent average

  bool has_pose = false;                 ///< the robot pose below is valid
  Transform3 T_field_robot;              ///< WPILib field frame (blue origin, NWU)
  std::array<double, 6> std_devs{};      ///< x, y, z (m), roll, pitch, yaw (rad)

  bool has_multitag = false;             ///< a multi-tag solve over the tags marked used_in_pose
  Transform3 T_field_camera;             ///< WPILib camera axes, from that solve
  double multitag_reprojection_px = 0;   ///< RMS reprojection error of that solve

  std::array<TagObservation, kMaxTags> tags{};
  std::uint8_t tag_count = 0;

  std::array<NoteObservation, kMaxNotes> notes{};
  std::uint8_t note_count = 0;

  std::int32_t sfm_state = -1;           ///< -1 not running, 0 initialising, 1 tracking, 2 lost
  std::int64_t sfm_map_points = 0;
  bool has_sfm_pose = false;             ///< the sfm map is in the field frame (metric) and this frame tracked
  Transform3 T_field_robot_sfm;          ///< the robot on the field from that map: T_field_camera x T_camera_robot
};

}  // namespace fovea::fw::nt4
