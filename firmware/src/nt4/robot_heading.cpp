#include "fovea/fw/nt4/robot_heading.hpp"

#include <cmath>
#include <utility>

namespace fovea::fw::nt4 {

std::optional<double> headingAtCaptureDeg(const InputSlot::Sample& sample, std::int64_t server_minus_local_us,
                                          std::int64_t capture_us, std::int64_t max_gap_us) {
  if (!sample.valid || sample.count < 1 || sample.server_time_us <= 0) return std::nullopt;
  const double yaw_deg = sample.values[0];
  // Robot code that does not compute the rate publishes 0: the heading is then the sample's.
  const double rate_deg_per_s = sample.count >= 2 ? sample.values[1] : 0.0;
  if (!std::isfinite(yaw_deg) || !std::isfinite(rate_deg_per_s)) return std::nullopt;
  const std::int64_t gap_us = capture_us - (sample.server_time_us - server_minus_local_us);
  if (gap_us > max_gap_us || gap_us < -max_gap_us) return std::nullopt;
  return yaw_deg + rate_deg_per_s * static_cast<double>(gap_us) * 1e-6;
}

Expected<std::unique_ptr<RobotHeadingFeed>> RobotHeadingFeed::start(ClientOptions options, std::string topic) {
  auto client = std::make_unique<Client>(std::move(options));
  const int input = client->core().addInput(topic);
  FOVEA_TRY(client->start());
  return std::unique_ptr<RobotHeadingFeed>(new RobotHeadingFeed(std::move(client), std::move(topic), input));
}

RobotHeadingFeed::RobotHeadingFeed(std::unique_ptr<Client> client, std::string topic, int input)
    : client_(std::move(client)), topic_(std::move(topic)), input_(input) {}

RobotHeadingFeed::~RobotHeadingFeed() {
  client_->stop();
}

bool RobotHeadingFeed::ready() const {
  return client_->status().synced && client_->core().input(input_).read().valid;
}

std::optional<double> RobotHeadingFeed::atCaptureDeg(std::int64_t capture_us, std::int64_t max_gap_us) const {
  if (!client_->status().synced) return std::nullopt;
  return headingAtCaptureDeg(client_->core().input(input_).read(), client_->offsetUs(), capture_us, max_gap_us);
}

}  // namespace fovea::fw::nt4
