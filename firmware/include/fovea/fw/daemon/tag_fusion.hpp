// Multi-camera tag fusion: the tags several cameras saw at (nearly) the same time, solved together into one robot
// pose. Camera threads offer their frames' observations; the offer that completes a set within the window solves it.
#pragma once

#include <array>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <vector>

#include "fovea/algo/core/fixed_vector.hpp"
#include "fovea/algo/geometry/pose3.hpp"
#include "fovea/algo/tags/field_pose.hpp"

namespace fovea::fw {

/// One fused solve.
struct FusedPose {
  std::int64_t capture_us = 0;      ///< the newest capture time of the set
  std::int64_t spread_us = 0;       ///< newest minus oldest capture time in the set
  std::uint32_t camera_mask = 0;    ///< bit i: camera i's tags took part
  int cameras = 0;
  int tags_used = 0;
  int tags_dropped = 0;
  geo::Pose3d T_field_robot;
  tags::PoseStdDevs std_devs;
};

/// Counters, read by the health line.
struct FusionStats {
  std::uint64_t offers = 0;   ///< frames with tags offered
  std::uint64_t solves = 0;   ///< sets of two or more cameras solved
  std::uint64_t fused = 0;    ///< solves that gave a pose
  std::uint64_t dropped = 0;  ///< fused poses the logger had not taken when the ring was full (oldest lost)
};

class TagFusion {
 public:
  /// Frames kept per camera: a camera whose pipelines take longer than the others' (the one that also runs notes
  /// and SfM) offers its frame of an instant after the others have offered newer ones; its partners are found
  /// among their last frames, not only their newest.
  static constexpr std::size_t kHistory = 4;

  /// Preallocates every buffer: `max_tags` observations for each of a camera's last kHistory frames, at most 32
  /// cameras.
  TagFusion(std::size_t cameras, int max_tags, std::int64_t window_us, const tags::EstimatorConfig& config);

  /// Camera thread, allocation-free: keeps camera `camera`'s observations of this frame and, when two or more
  /// cameras (this one among them) have a frame with tags within the window either side of this capture time,
  /// solves this frame with each other camera's nearest such frame. The fused pose is returned (for the robot)
  /// and kept for the logger.
  std::optional<FusedPose> offer(std::size_t camera, const tags::CameraTags& view);

  /// Logger thread: moves the fused poses not yet taken into `out` (appended, oldest first).
  void take(std::vector<FusedPose>& out);

  [[nodiscard]] FusionStats stats() const;
  [[nodiscard]] std::int64_t windowUs() const { return window_us_; }

 private:
  struct Slot {
    FixedVector<tags::TagObservation> observations;
    const geo::CameraIntrinsics* intrinsics = nullptr;
    geo::Pose3d T_robot_camera;
    std::int64_t capture_us = 0;
    bool has = false;
  };
  static constexpr std::size_t kRing = 64;

  mutable std::mutex mutex_;
  std::size_t cameras_;
  std::vector<Slot> slots_;              // camera c's last frames: slots_[c * kHistory + h]
  std::vector<std::uint8_t> next_slot_;  // per camera: the history slot its next frame overwrites
  std::vector<tags::CameraTags> views_;
  std::vector<std::uint8_t> view_camera_;
  tags::FieldSolver solver_;
  tags::EstimatorConfig config_;
  std::int64_t window_us_;
  std::array<FusedPose, kRing> ring_{};
  std::size_t ring_head_ = 0, ring_count_ = 0;
  FusionStats stats_;
};

}  // namespace fovea::fw
