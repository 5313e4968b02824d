// The robot's gyro heading for a recording: Limelight's robot_orientation_set, which robot code publishes every
// loop ([yaw, yaw rate, pitch, pitch rate, roll, roll rate], degrees and degrees/s, WPILib field frame, CCW
// positive), read over NT4 and carried to each frame's capture time (docs/RECORDING.md, "The robot's heading").
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/fw/nt4/client.hpp"
#include "fovea/fw/nt4/client_core.hpp"

namespace fovea::fw::nt4 {

/// The heading at `capture_us` (local CLOCK_MONOTONIC) from a robot_orientation_set sample stamped in server
/// time: its yaw moved by its yaw rate over the time from the sample to the capture (the robot's loop is 20 ms:
/// at 300 deg/s a frame can be 6 deg from the last sample). Nothing when there is no sample, no server time to
/// place it, a non-finite yaw or rate, or more than `max_gap_us` between sample and capture (either way).
/// `server_minus_local_us` is the client's clock offset.
[[nodiscard]] std::optional<double> headingAtCaptureDeg(const InputSlot::Sample& sample,
                                                        std::int64_t server_minus_local_us, std::int64_t capture_us,
                                                        std::int64_t max_gap_us);

/// An NT4 client that subscribes to one robot_orientation_set topic and publishes nothing.
class RobotHeadingFeed {
 public:
  /// Starts the network thread (it connects, and reconnects, in the background). kIo when it cannot start.
  [[nodiscard]] static Expected<std::unique_ptr<RobotHeadingFeed>> start(ClientOptions options, std::string topic);
  ~RobotHeadingFeed();
  RobotHeadingFeed(const RobotHeadingFeed&) = delete;
  RobotHeadingFeed& operator=(const RobotHeadingFeed&) = delete;

  /// The heading at a frame's capture (headingAtCaptureDeg on the newest sample); nothing until the clocks are
  /// synced.
  [[nodiscard]] std::optional<double> atCaptureDeg(std::int64_t capture_us, std::int64_t max_gap_us) const;
  /// Whether the clocks are synced and a sample has come (what a recording waits for before its first frame).
  [[nodiscard]] bool ready() const;
  [[nodiscard]] const std::string& topic() const { return topic_; }
  [[nodiscard]] ClientStatus status() const { return client_->status(); }

 private:
  RobotHeadingFeed(std::unique_ptr<Client> client, std::string topic, int input);
  std::unique_ptr<Client> client_;
  std::string topic_;
  int input_ = -1;
};

}  // namespace fovea::fw::nt4
