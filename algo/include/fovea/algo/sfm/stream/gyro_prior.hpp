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

/// A heading feed sampled at its own times (NT4's robot_orientation_set arrives at the robot's loop rate, not the
/// camera's), carried to any time near its newest sample at the rate of the last two distinct samples (the feed's
/// own yaw-rate field is often left 0 by robot code, so it is not trusted). A time further than max_age_us from
/// the newest sample (before or after it: the clocks disagree) has no heading. A sample pair turning faster
/// than max_rate_rad_per_s gives no rate (a gyro re-zeroed by the robot code, or a heading that wrapped in a unit
/// the robot did not say): the newest heading is then held. Headings stay as the feed gives them (unwrapped, if
/// it unwraps); only the rate wraps the difference. Plain data: no allocation.
class HeadingTrack {
 public:
  static constexpr double kDefaultMaxRateRadPerS = 1000.0 * geo::kRadPerDeg;

  explicit HeadingTrack(std::int64_t max_age_us = 100'000, double max_rate_rad_per_s = kDefaultMaxRateRadPerS)
      : max_age_us_(max_age_us), max_rate_rad_per_us_(max_rate_rad_per_s * 1e-6) {}

  /// A sample: its heading and the time it was measured. The same sample again (same time) changes nothing.
  void offer(double yaw_rad, std::int64_t sample_us) {
    if (have_last_ && sample_us == last_us_) return;
    // The rate from the sample before, when that is recent enough to say anything about now.
    have_rate_ = have_last_ && sample_us > last_us_ && sample_us - last_us_ <= max_age_us_;
    if (have_rate_) {
      rate_rad_per_us_ = geo::wrapAngleRad(yaw_rad - last_yaw_rad_) / static_cast<double>(sample_us - last_us_);
      have_rate_ = std::abs(rate_rad_per_us_) <= max_rate_rad_per_us_;
    }
    last_yaw_rad_ = yaw_rad;
    last_us_ = sample_us;
    have_last_ = true;
  }

  /// The heading at `t_us` (the samples' clock): false when there is no sample within max_age_us of it.
  [[nodiscard]] bool at(std::int64_t t_us, double& yaw_rad) const {
    const std::int64_t age_us = t_us - last_us_;
    if (!have_last_ || age_us > max_age_us_ || age_us < -max_age_us_) return false;
    yaw_rad = last_yaw_rad_ + (have_rate_ ? rate_rad_per_us_ * static_cast<double>(age_us) : 0.0);
    return true;
  }

  /// Whether the newest sample came with a rate (a recent sample before it, not a jump).
  [[nodiscard]] bool hasRate() const { return have_rate_; }
  [[nodiscard]] std::int64_t maxAgeUs() const { return max_age_us_; }
  [[nodiscard]] double maxRateRadPerUs() const { return max_rate_rad_per_us_; }

 private:
  std::int64_t max_age_us_;
  double max_rate_rad_per_us_;
  bool have_last_ = false, have_rate_ = false;
  double last_yaw_rad_ = 0, rate_rad_per_us_ = 0;
  std::int64_t last_us_ = 0;
};

/// The heading at each frame's capture time (a HeadingTrack of the feed) and the camera's turn since the previous
/// frame. A turn needs a heading at both frames; a turn faster than max_rate_rad_per_s is no turn: no robot
/// turns like that, a gyro re-zeroed by the robot code does, and as a prior it would throw every track off.
/// Plain data: no allocation.
class GyroTurns {
 public:
  static constexpr double kDefaultMaxRateRadPerS = HeadingTrack::kDefaultMaxRateRadPerS;

  explicit GyroTurns(std::int64_t max_age_us = 100'000, double max_rate_rad_per_s = kDefaultMaxRateRadPerS)
      : track_(max_age_us, max_rate_rad_per_s) {}

  /// Feeds frame `capture_us` (the cameras' clock) with the newest sample (`has_sample`, its heading and the
  /// time it was measured, same clock). True with R_cur_prev set when the turn since the previous frame is known.
  bool next(const Eigen::Matrix3d& R_robot_camera, std::int64_t capture_us, bool has_sample, double yaw_rad,
            std::int64_t sample_us, Eigen::Matrix3d& R_cur_prev) {
    if (has_sample) track_.offer(yaw_rad, sample_us);
    double yaw_now = 0;
    const bool fresh = has_sample && track_.at(capture_us, yaw_now);
    // Frames captured at the same time (or out of order) cannot be told apart from a jump: no turn.
    const std::int64_t dt_us = capture_us - prev_capture_us_;
    const bool turn =
        fresh && have_prev_ && dt_us > 0 &&
        std::abs(geo::wrapAngleRad(yaw_now - prev_yaw_rad_)) <= track_.maxRateRadPerUs() * static_cast<double>(dt_us);
    if (turn) R_cur_prev = cameraRotationFromYaw(R_robot_camera, prev_yaw_rad_, yaw_now);
    have_prev_ = fresh;
    prev_yaw_rad_ = yaw_now;
    prev_capture_us_ = capture_us;
    return turn;
  }

  [[nodiscard]] std::int64_t maxAgeUs() const { return track_.maxAgeUs(); }
  [[nodiscard]] double maxRateRadPerS() const { return track_.maxRateRadPerUs() * 1e6; }

 private:
  HeadingTrack track_;
  bool have_prev_ = false;
  double prev_yaw_rad_ = 0;
  std::int64_t prev_capture_us_ = 0;
};

}  // namespace fovea::sfm::stream
