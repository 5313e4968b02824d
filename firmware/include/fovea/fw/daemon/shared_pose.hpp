// The robot's newest field pose from any camera (or the multi-camera fusion), shared between the camera threads:
// a camera that sees no tag itself learns from it where tags will appear and which flip of a lone tag is right.
#pragma once

#include <cstdint>
#include <mutex>

#include "fovea/algo/geometry/pose3.hpp"

namespace fovea::fw {

class SharedRobotPose {
 public:
  /// Camera thread, allocation-free: keeps the pose when it is newer (capture time) than the one held.
  void offer(const geo::Pose3d& T_field_robot, std::int64_t capture_us) {
    const std::lock_guard lock(mutex_);
    if (valid_ && capture_us <= capture_us_) return;
    T_field_robot_ = T_field_robot;
    capture_us_ = capture_us;
    valid_ = true;
  }

  /// The newest pose and its capture time; false before any camera made one.
  bool latest(geo::Pose3d& T_field_robot, std::int64_t& capture_us) const {
    const std::lock_guard lock(mutex_);
    if (!valid_) return false;
    T_field_robot = T_field_robot_;
    capture_us = capture_us_;
    return true;
  }

 private:
  // Six cameras at 30 fps take this lock ~360 times a second for a 64-byte copy: a mutex costs nothing here.
  mutable std::mutex mutex_;
  geo::Pose3d T_field_robot_;
  std::int64_t capture_us_ = 0;
  bool valid_ = false;
};

}  // namespace fovea::fw
