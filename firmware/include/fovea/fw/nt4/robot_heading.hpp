// The robot's gyro heading for a recording: Limelight's robot_orientation_set, which robot code publishes every
// loop ([yaw, yaw rate, pitch, ...], degrees, WPILib field frame, CCW positive), read over NT4 and carried to
// each frame's capture time (docs/CAMERAS.md, `fovea record`).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "fovea/algo/core/error.hpp"
#include "fovea/algo/sfm/stream/gyro_prior.hpp"
#include "fovea/fw/nt4/client.hpp"
#include "fovea/fw/nt4/client_core.hpp"

namespace fovea::fw::nt4 {

/// A robot_orientation_set sample in the local clock (CLOCK_MONOTONIC): its yaw and when it was measured.
struct PlacedHeading {
  double yaw_rad = 0;
  std::int64_t local_us = 0;
};

/// Places a sample stamped in server time (`server_minus_local_us`: the client's clock offset). Nothing for no
/// sample, an empty one, one without a server time (it cannot be put against a capture), or a non-finite yaw.
[[nodiscard]] std::optional<PlacedHeading> placeHeadingSample(const InputSlot::Sample& sample,
                                                              std::int64_t server_minus_local_us);

/// An NT4 client that subscribes to one robot_orientation_set topic and publishes nothing. The heading at a
/// capture is the newest sample's, carried to it at the rate of the last two distinct samples seen
/// (sfm::stream::HeadingTrack, as the sfm pipeline carries the daemon's: the feed's own rate field is often 0);
/// none when the newest sample is further than `max_gap_us` from the capture.
class RobotHeadingFeed {
 public:
  /// Starts the network thread (it connects, and reconnects, in the background). kIo when it cannot start.
  [[nodiscard]] static Expected<std::unique_ptr<RobotHeadingFeed>> start(ClientOptions options, std::string topic,
                                                                         std::int64_t max_gap_us);
  ~RobotHeadingFeed();
  RobotHeadingFeed(const RobotHeadingFeed&) = delete;
  RobotHeadingFeed& operator=(const RobotHeadingFeed&) = delete;

  /// Takes the newest sample into the track (nothing until the clocks are synced). The feed keeps only its
  /// newest sample, so a caller that polls faster than the robot publishes sees every one.
  void poll();
  /// poll(), then the heading at `capture_us` (local clock, degrees). Call it once per frame, in capture order.
  [[nodiscard]] std::optional<double> atCaptureDeg(std::int64_t capture_us);
  /// Whether the track's newest sample is recent and came with a rate (two recent samples seen): what a recording
  /// waits for (polling) before its first frame, so that the first frame's heading is carried too.
  [[nodiscard]] bool ready() const;
  [[nodiscard]] const std::string& topic() const { return topic_; }
  [[nodiscard]] ClientStatus status() const { return client_->status(); }

 private:
  RobotHeadingFeed(std::unique_ptr<Client> client, std::string topic, int input, std::int64_t max_gap_us);
  std::unique_ptr<Client> client_;
  std::string topic_;
  int input_ = -1;
  sfm::stream::HeadingTrack track_;
};

}  // namespace fovea::fw::nt4
