// Frame conventions fovea meets at its edges: WPILib (NWU field, X-forward camera), OpenCV camera, roll-pitch-yaw.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::geo {

// Frames used across fovea (every transform T_a_b names them):
//  field       WPILib field frame: North-West-Up, origin at the blue alliance wall's right corner,
//              X along the field toward the red wall, Y to the left seen from blue, Z up. Metres.
//  robot       WPILib robot frame: X forward, Y left, Z up, origin on the floor under the robot's centre.
//  camera      OpenCV camera frame: x right, y down, z forward along the optical axis (what PnP returns).
//  camera_wpi  WPILib's camera frame (PhotonVision's "camera-to-target" space): X forward, Y left, Z up.

/// Rotation taking OpenCV camera-frame vectors to WPILib camera-frame vectors: X_wpi = z_cv, Y_wpi = -x_cv,
/// Z_wpi = -y_cv.
template <class S>
Mat3<S> R_cameraWpi_camera() {
  Mat3<S> R;
  R << S(0), S(0), S(1),  //
      S(-1), S(0), S(0),  //
      S(0), S(-1), S(0);
  return R;
}

/// Rotation from WPILib roll, pitch, yaw in radians. WPILib's Rotation3d(roll, pitch, yaw) applies extrinsic
/// rotations about the fixed X, then Y, then Z axes, so R = Rz(yaw) * Ry(pitch) * Rx(roll). A positive pitch turns
/// +X toward -Z: a camera tilted up has a negative pitch.
template <class S>
Mat3<S> rotationFromRpy(S roll_rad, S pitch_rad, S yaw_rad) {
  using AA = Eigen::AngleAxis<S>;
  return (AA(yaw_rad, Vec3<S>::UnitZ()) * AA(pitch_rad, Vec3<S>::UnitY()) * AA(roll_rad, Vec3<S>::UnitX()))
      .toRotationMatrix();
}

/// Roll, pitch, yaw in radians of R = Rz(yaw) Ry(pitch) Rx(roll); pitch in [-pi/2, pi/2].
template <class S>
Vec3<S> rpyFromRotation(const Mat3<S>& R) {
  const S pitch = std::asin(std::clamp(-R(2, 0), S(-1), S(1)));
  if (std::abs(R(2, 0)) > S(1) - S(1e-9)) {  // gimbal lock: put the whole yaw-roll freedom into yaw
    return Vec3<S>(S(0), pitch, std::atan2(-R(0, 1), R(1, 1)));
  }
  return Vec3<S>(std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0)));
}

/// T_robot_camera (OpenCV camera frame) from a WPILib-style mounting: the camera's position in the robot frame
/// in metres and its orientation as roll, pitch, yaw of the WPILib camera frame, in radians.
/// Example: a camera 0.3 m forward, 0.5 m up, tilted 20 deg up is (0.3, 0, 0.5, 0, -20 deg, 0).
template <class S>
Pose3<S> T_robot_cameraFromMount(S x_m, S y_m, S z_m, S roll_rad, S pitch_rad, S yaw_rad) {
  return Pose3<S>(rotationFromRpy(roll_rad, pitch_rad, yaw_rad) * R_cameraWpi_camera<S>(), Vec3<S>(x_m, y_m, z_m));
}

/// A planar pose on the field: x, y in metres and heading in radians (WPILib Pose2d).
template <class S>
struct Pose2 {
  S x_m = 0;
  S y_m = 0;
  S theta_rad = 0;
};

/// The planar part of a robot pose (its yaw taken from the rotation's X axis projected on the floor).
template <class S>
Pose2<S> toPose2(const Pose3<S>& T_field_robot) {
  return {T_field_robot.t.x(), T_field_robot.t.y(), std::atan2(T_field_robot.R(1, 0), T_field_robot.R(0, 0))};
}

/// Wraps an angle to (-pi, pi].
template <class S>
S wrapAngleRad(S angle_rad) {
  constexpr S kPi = std::numbers::pi_v<S>;
  S a = std::fmod(angle_rad + kPi, S(2) * kPi);
  if (a <= S(0)) a += S(2) * kPi;
  return a - kPi;
}

}  // namespace fovea::geo
