// The camera's rotation between two frames from the robot's gyro heading: the streaming mapper's rotation
// prior (BasicStreamMapper::process). The robot drives on the floor, so its heading (yaw about the field's z,
// WPILib's CCW-positive convention) is all of its rotation the gyro needs to give; the camera turns with it
// through its mounting.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>

#include "fovea/algo/geometry/conventions.hpp"
#include "fovea/algo/geometry/units.hpp"

namespace fovea::sfm::stream {

/// R_cur_prev: a direction fixed on the field, in the previous frame's camera coordinates, to the same direction
/// in this frame's. `R_robot_camera` is the mounting's rotation (camera axes in the robot frame); the headings
/// are in radians (their difference may wrap: only its sine and cosine are used).
[[nodiscard]] inline Eigen::Matrix3d cameraRotationFromYaw(const Eigen::Matrix3d& R_robot_camera, double yaw_prev_rad,
                                                           double yaw_cur_rad) {
  // camera(prev) -> robot(prev) -> field -> robot(cur) -> camera(cur); the robot frames differ by a turn about z.
  const Eigen::Matrix3d R_cur_prev_robot =
      Eigen::AngleAxisd(yaw_prev_rad - yaw_cur_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return R_robot_camera.transpose() * R_cur_prev_robot * R_robot_camera;
}

/// The heading at each frame's capture time from a feed sampled at its own times (NT4's robot_orientation_set
/// arrives at the robot's loop rate, not the camera's), and the camera's turn since the previous frame. A
/// sample's heading is carried to the capture time at the rate of the last two distinct samples (the feed's
/// own yaw-rate field is often left 0 by robot code, so it is not trusted); a frame whose newest sample is older
/// than max_age_us (or newer: the clocks disagree) has no heading, and a turn needs a heading at both frames.
/// A turn faster than max_rate_rad_per_s is no turn: no robot turns like that, a gyro re-zeroed by the robot code
/// (or a heading that wrapped in a unit the robot did not say) does, and as a prior it would throw every track
/// off; a sample pair that fast gives no rate either. Plain data: no allocation.
class GyroTurns {
 public:
  static constexpr double kDefaultMaxRateRadPerS = 1000.0 * geo::kRadPerDeg;

  explicit GyroTurns(std::int64_t max_age_us = 100'000, double max_rate_rad_per_s = kDefaultMaxRateRadPerS)
      : max_age_us_(max_age_us), max_rate_rad_per_us_(max_rate_rad_per_s * 1e-6) {}

  /// Feeds frame `capture_us` (the cameras' clock) with the newest sample (`has_sample`, its heading and the
  /// time it was measured, same clock). True with R_cur_prev set when the turn since the previous frame is known.
  bool next(const Eigen::Matrix3d& R_robot_camera, std::int64_t capture_us, bool has_sample, double yaw_rad,
            std::int64_t sample_us, Eigen::Matrix3d& R_cur_prev) {
    if (has_sample && (!have_last_ || sample_us != last_us_)) {
      // A new sample: the rate from the one before, when that is recent enough to say anything about now.
      have_rate_ = have_last_ && sample_us > last_us_ && sample_us - last_us_ <= max_age_us_;
      if (have_rate_) {
        rate_rad_per_us_ = geo::wrapAngleRad(yaw_rad - last_yaw_rad_) / static_cast<double>(sample_us - last_us_);
        have_rate_ = std::abs(rate_rad_per_us_) <= max_rate_rad_per_us_;
      }
      last_yaw_rad_ = yaw_rad;
      last_us_ = sample_us;
      have_last_ = true;
    }
    const std::int64_t age_us = capture_us - last_us_;
    const bool fresh = has_sample && have_last_ && age_us <= max_age_us_ && age_us >= -max_age_us_;
    const double yaw_now = last_yaw_rad_ + (have_rate_ ? rate_rad_per_us_ * static_cast<double>(age_us) : 0.0);
    // Frames captured at the same time (or out of order) cannot be told apart from a jump: no turn.
    const std::int64_t dt_us = capture_us - prev_capture_us_;
    const bool turn =
        fresh && have_prev_ && dt_us > 0 &&
        std::abs(geo::wrapAngleRad(yaw_now - prev_yaw_rad_)) <= max_rate_rad_per_us_ * static_cast<double>(dt_us);
    if (turn) R_cur_prev = cameraRotationFromYaw(R_robot_camera, prev_yaw_rad_, yaw_now);
    have_prev_ = fresh;
    prev_yaw_rad_ = yaw_now;
    prev_capture_us_ = capture_us;
    return turn;
  }

  [[nodiscard]] std::int64_t maxAgeUs() const { return max_age_us_; }
  [[nodiscard]] double maxRateRadPerS() const { return max_rate_rad_per_us_ * 1e6; }

 private:
  std::int64_t max_age_us_;
  double max_rate_rad_per_us_;
  bool have_last_ = false, have_rate_ = false, have_prev_ = false;
  double last_yaw_rad_ = 0, rate_rad_per_us_ = 0, prev_yaw_rad_ = 0;
  std::int64_t last_us_ = 0, prev_capture_us_ = 0;
};

}  // namespace fovea::sfm::stream
