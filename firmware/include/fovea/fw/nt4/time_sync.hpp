// NT4 time synchronisation (Cristian's algorithm, spec "Timestamps"): RTT probes on topic -1, the lowest-RTT
// sample defines the offset from the local clock (CLOCK_MONOTONIC, us) to the server's time base.
#pragma once

#include <cstdint>
#include <optional>

namespace fovea::fw::nt4 {

class TimeSync {
 public:
  /// Forgets every sample (a new connection has a new server, maybe a new server clock).
  void reset() { *this = TimeSync{}; }

  /// Handles the server's reply to an RTT probe: `server_time_us` is the reply's timestamp, `probe_local_us`
  /// the local time the probe carried as its value, `now_local_us` the local time of arrival. Returns true when
  /// the sample became the one in use (its RTT is the lowest so far). Replies from the future (probe value later
  /// than now) are ignored.
  bool onReply(std::int64_t server_time_us, std::int64_t probe_local_us, std::int64_t now_local_us);

  [[nodiscard]] bool synced() const { return offset_us_.has_value(); }
  /// server time = local time + offset (valid once synced()).
  [[nodiscard]] std::int64_t offsetUs() const { return offset_us_.value_or(0); }
  [[nodiscard]] std::int64_t bestRttUs() const { return best_rtt_us_; }
  /// Local time of the last reply of any RTT, for aliveness and PhotonVision's `timeSinceLastPong`.
  [[nodiscard]] std::optional<std::int64_t> lastReplyLocalUs() const { return last_reply_local_us_; }
  /// A local time converted to the server's time base; nullopt before the first sync.
  [[nodiscard]] std::optional<std::int64_t> toServer(std::int64_t local_us) const {
    if (!offset_us_) return std::nullopt;
    return local_us + *offset_us_;
  }

 private:
  std::optional<std::int64_t> offset_us_;
  std::int64_t best_rtt_us_ = 0;
  std::optional<std::int64_t> last_reply_local_us_;
};

inline bool TimeSync::onReply(std::int64_t server_time_us, std::int64_t probe_local_us, std::int64_t now_local_us) {
  const std::int64_t rtt = now_local_us - probe_local_us;
  if (rtt < 0) return false;
  last_reply_local_us_ = now_local_us;
  if (offset_us_ && rtt >= best_rtt_us_) return false;
  best_rtt_us_ = rtt;
  // The server stamped its reply about half an RTT before it arrived: server(now) = server_time + rtt / 2.
  offset_us_ = server_time_us + rtt / 2 - now_local_us;
  return true;
}

}  // namespace fovea::fw::nt4
