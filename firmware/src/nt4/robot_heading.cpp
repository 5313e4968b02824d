#include "fovea/fw/nt4/robot_heading.hpp"

#include <cmath>
#include <utility>

#include "fovea/algo/geometry/units.hpp"
#include "fovea/hal/clock.hpp"

namespace fovea::fw::nt4 {

std::optional<PlacedHeading> placeHeadingSample(const InputSlot::Sample& sample, std::int64_t server_minus_local_us) {
  if (!sample.valid || sample.count < 1 || sample.server_time_us <= 0 || !std::isfinite(sample.values[0])) {
    return std::nullopt;
  }
  return PlacedHeading{sample.values[0] * geo::kRadPerDeg, sample.server_time_us - server_minus_local_us};
}

Expected<std::unique_ptr<RobotHeadingFeed>> RobotHeadingFeed::start(ClientOptions options, std::string topic,
                                                                    std::int64_t max_gap_us) {
  auto client = std::make_unique<Client>(std::move(options));
  const int input = client->core().addInput(topic);
  FOVEA_TRY(client->start());
  return std::unique_ptr<RobotHeadingFeed>(
      new RobotHeadingFeed(std::move(client), std::move(topic), input, max_gap_us));
}

RobotHeadingFeed::RobotHeadingFeed(std::unique_ptr<Client> client, std::string topic, int input,
                                   std::int64_t max_gap_us)
    : client_(std::move(client)), topic_(std::move(topic)), input_(input), track_(max_gap_us) {}

RobotHeadingFeed::~RobotHeadingFeed() {
  client_->stop();
}

void RobotHeadingFeed::poll() {
  if (!client_->status().synced) return;  // the offset is not known yet: no sample can be placed
  if (const auto placed = placeHeadingSample(client_->core().input(input_).read(), client_->offsetUs())) {
    track_.offer(placed->yaw_rad, placed->local_us);
  }
}

bool RobotHeadingFeed::ready() const {
  double yaw_rad = 0;
  return track_.hasRate() && track_.at(hal::monotonicUs(), yaw_rad);
}

std::optional<double> RobotHeadingFeed::atCaptureDeg(std::int64_t capture_us) {
  poll();
  double yaw_rad = 0;
  if (!track_.at(capture_us, yaw_rad)) return std::nullopt;
  return yaw_rad * geo::kDegPerRad;
}

}  // namespace fovea::fw::nt4
